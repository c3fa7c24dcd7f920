"""Field-reading speed: foamlib (what cfdem_collapse.output.foam_fields uses) vs PyFoam on the same OpenFOAM field file.

Renders a preset case (default: the paper's resolution, h_i = 30 d_p, a
75 x 40 x 5 = 15 000-cell box), meshes it with blockMesh and lets OpenFOAM
write a nonuniform volVectorField, the cell centres C
(``postProcess -func writeCellCentres``), once in ASCII and once in binary
(foamFormatConvert). Each reader then turns the same file into an
(n_cells, 3) float64 array:

  - foamlib: FoamFieldFile(path).internal_field (a fresh object each time, so
    nothing is cached);
  - PyFoam, parsed: ParsedParameterFile(path)["internalField"] to numpy;
  - PyFoam, unparsed: ParsedParameterFile(path, listLengthUnparsed=...) and
    UnparsedList.toNumpy (its fast path for long ASCII lists);
  - PyFoam, binary: ParsedParameterFile(path, binaryMode=True) and the raw
    bytes to numpy.

The arrays are checked equal, and the best of `repeats` times is reported
with its ratio to foamlib's on the same file (ratio > 1: PyFoam is slower).
PyFoam is in the optional "bench" extra (pip install -e .[bench]).

    .venv/bin/python benchmarks/bench_field_readers.py [resolution] [repeats]
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from foamlib import FoamFieldFile

from cfdem_collapse.case.cfd import cell_counts
from cfdem_collapse.case.render import render_case
from cfdem_collapse.run.solver_env import run_foam
from cfdem_collapse.scene.presets import PAPER_RESOLUTION, preset


def foam(args: list[str], case: Path) -> None:
    result = run_foam(args, case)
    if result.returncode != 0:
        raise RuntimeError(f"{args} failed:\n{result.stdout[-2000:]}\n{result.stderr[-2000:]}")


def field_files(root: Path, resolution: int) -> tuple[Path, Path, int]:
    """(ASCII file, binary file, n_cells) of the cell centres C, written by OpenFOAM."""
    scene = preset("inertial", "M", resolution)
    render_case(scene, root / "case")
    cfd = root / "case" / "CFD"
    foam(["blockMesh"], cfd)
    foam(["postProcess", "-func", "writeCellCentres", "-time", "0"], cfd)
    shutil.copytree(cfd, root / "binary")
    binary = root / "binary"
    foam(["foamDictionary", "system/controlDict", "-entry", "writeFormat", "-set", "binary"], binary)
    foam(["foamFormatConvert", "-time", "0"], binary)
    nx, ny, nz = cell_counts(scene)
    return cfd / "0" / "C", binary / "0" / "C", nx * ny * nz


def best_of(fn: Callable[[], np.ndarray], repeats: int) -> tuple[float, np.ndarray]:
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    assert result is not None
    return min(times), result


def main(resolution: int = PAPER_RESOLUTION, repeats: int = 3) -> None:
    try:
        from PyFoam.RunDictionary.ParsedParameterFile import ParsedParameterFile
    except ImportError:
        sys.exit("PyFoam is not installed: pip install -e '.[bench]'")

    def foamlib_reader(path: Path) -> Callable[[], np.ndarray]:
        return lambda: np.asarray(FoamFieldFile(path).internal_field, dtype=np.float64)

    def pyfoam_parsed(path: Path) -> Callable[[], np.ndarray]:
        return lambda: np.array([list(v) for v in ParsedParameterFile(path)["internalField"].val], dtype=np.float64)

    def pyfoam_unparsed(path: Path) -> Callable[[], np.ndarray]:
        def read() -> np.ndarray:
            field = ParsedParameterFile(path, listLengthUnparsed=100)["internalField"].val
            number = r"([-+0-9.eE]+)"
            rows = field.toNumpy(rf"\({number} {number} {number}\)", [("x", "f8"), ("y", "f8"), ("z", "f8")])
            return np.column_stack([rows["x"], rows["y"], rows["z"]])

        return read

    def pyfoam_binary(path: Path) -> Callable[[], np.ndarray]:
        def read() -> np.ndarray:
            raw = ParsedParameterFile(path, binaryMode=True)["internalField"].val.data
            return np.frombuffer(raw.encode("latin-1"), dtype="<f8").reshape(-1, 3)

        return read

    with tempfile.TemporaryDirectory() as tmp:
        ascii_file, binary_file, n_cells = field_files(Path(tmp), resolution)
        print(f"field C (volVectorField), {n_cells} cells; best of {repeats}")
        rows = []
        for label, path, readers in (
            ("ascii", ascii_file, {"PyFoam parsed": pyfoam_parsed, "PyFoam unparsed+toNumpy": pyfoam_unparsed}),
            ("binary", binary_file, {"PyFoam binaryMode": pyfoam_binary}),
        ):
            size_mb = path.stat().st_size / 1e6
            base, reference = best_of(foamlib_reader(path), repeats)
            assert reference.shape == (n_cells, 3)
            rows.append((label, "foamlib", size_mb, base, 1.0))
            for name, make in readers.items():
                elapsed, values = best_of(make(path), repeats)
                # PyFoam keeps ASCII numbers as written; foamlib too: both must give the same doubles
                assert np.array_equal(values, reference), f"{name} disagrees with foamlib on {label}"
                rows.append((label, name, size_mb, elapsed, elapsed / base))
        print(f"{'format':7s} {'reader':26s} {'MB':>7s} {'time (s)':>10s} {'x foamlib':>10s}")
        for label, name, size_mb, elapsed, ratio in rows:
            print(f"{label:7s} {name:26s} {size_mb:7.2f} {elapsed:10.4f} {ratio:10.1f}")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
