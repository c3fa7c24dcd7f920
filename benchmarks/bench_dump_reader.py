"""Dump-reading speed: cfdem_collapse.output.dumps.read_frames vs pandas.read_csv on the same bytes.

Writes a LIGGGHTS-format text dump (n_frames x n_atoms, the columns of our
release run) to a temporary folder, then times
  - read_frames: the streaming reader (header parsing + numpy's C text parser);
  - pandas.read_csv (C engine) on the numeric lines alone, its best case: the
    same bytes with the ITEM headers stripped, read in one call;
  - pyarrow.csv on the same stripped bytes, if installed.
Reports MB/s and the ratio to pandas (best of 3 in one process).

    .venv/bin/python benchmarks/bench_dump_reader.py [n_atoms] [n_frames]
"""

from __future__ import annotations

import io
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from cfdem_collapse.output.dumps import read_frames

COLUMNS = "id type x y z vx vy vz radius mass".split()


def write_dump(path: Path, n_atoms: int, n_frames: int, rng: np.random.Generator) -> bytes:
    """A dump with LIGGGHTS' %g-style numbers; returns the stripped numeric bytes too."""
    numeric = io.BytesIO()
    with open(path, "wb") as out:
        for frame in range(n_frames):
            data = rng.random((n_atoms, len(COLUMNS)))
            data[:, 0] = np.arange(1, n_atoms + 1)
            data[:, 1] = 1
            block = io.BytesIO()
            np.savetxt(block, data, fmt=["%d", "%d"] + ["%.9g"] * (len(COLUMNS) - 2))
            header = (
                f"ITEM: TIMESTEP\n{frame * 1000}\nITEM: NUMBER OF ATOMS\n{n_atoms}\n"
                "ITEM: BOX BOUNDS ff ff pp\n0 0.05\n0 0.028\n0 0.01\n"
                f"ITEM: ATOMS {' '.join(COLUMNS)}\n"
            )
            out.write(header.encode())
            out.write(block.getvalue())
            numeric.write(block.getvalue())
    return numeric.getvalue()


def best_of(fn, repeats: int = 3) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main(n_atoms: int = 20000, n_frames: int = 20) -> None:
    rng = np.random.default_rng(1)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "dump.liggghts"
        numeric = write_dump(path, n_atoms, n_frames, rng)
        size_mb = path.stat().st_size / 1e6

        def ours() -> None:
            total = sum(frame.data.shape[0] for frame in read_frames(path))
            assert total == n_atoms * n_frames

        def with_pandas() -> None:
            table = pd.read_csv(io.BytesIO(numeric), sep=" ", header=None, engine="c")
            assert len(table) == n_atoms * n_frames

        results = {"read_frames": best_of(ours), "pandas.read_csv (stripped)": best_of(with_pandas)}
        try:
            from pyarrow import csv as pa_csv

            options = pa_csv.ParseOptions(delimiter=" ")
            read_opts = pa_csv.ReadOptions(autogenerate_column_names=True)
            results["pyarrow.csv (stripped)"] = best_of(
                lambda: pa_csv.read_csv(io.BytesIO(numeric), read_options=read_opts, parse_options=options)
            )
        except ImportError:
            pass
    base = results["pandas.read_csv (stripped)"]
    print(f"dump: {n_frames} frames x {n_atoms} atoms x {len(COLUMNS)} columns = {size_mb:.1f} MB")
    for name, seconds in results.items():
        print(f"{name:28s} {seconds:7.3f} s  {size_mb / seconds:7.1f} MB/s  time ratio to pandas {seconds / base:5.2f}")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
