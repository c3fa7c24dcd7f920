"""Streaming reader for LIGGGHTS / LAMMPS text dumps (`dump custom`).

A dump is a sequence of frames, each

    ITEM: TIMESTEP / <step> / ITEM: NUMBER OF ATOMS / <n> /
    ITEM: BOX BOUNDS <flags> / 3 lines / ITEM: ATOMS <names...> / n lines

in one file or in one file per frame. Columns are found by the header's names,
so any column order works. Frames are yielded one at a time (memory stays at
one frame). No library reads this format as a stream of
frames, so this module memory-maps a file, splits it at its ITEM lines and
hands each frame's numeric block to pandas.read_csv (C engine);
benchmarks/bench_dump_reader.py measures the cost of the split against pandas
reading the stripped bytes in one call.
"""

from __future__ import annotations

import io
import mmap
import re
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from cfdem_collapse.errors import DumpFormatError, MissingFileError

__all__ = ["DumpFormatError", "Frame", "dump_files", "read_file", "read_frames"]


@dataclass(frozen=True)
class Frame:
    """One dump frame: step, box bounds (3 x 2) and per-atom columns."""

    step: int
    box: np.ndarray
    columns: tuple[str, ...]
    data: np.ndarray  # (n_atoms, n_columns)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[:, self.columns.index(name)]
        except ValueError:
            raise KeyError(f"dump has no column {name!r}; it has {list(self.columns)}") from None

    def __len__(self) -> int:
        return self.data.shape[0]

    def select(self, mask: np.ndarray) -> Frame:
        """The frame restricted to the atoms where mask is true."""
        return Frame(self.step, self.box, self.columns, self.data[mask])


def _parse_block(block: bytes | memoryview, n_columns: int) -> np.ndarray:
    """Numbers of a frame's atom lines, parsed by pandas' C CSV engine."""
    table = pd.read_csv(io.BytesIO(block), sep=" ", header=None, engine="c", dtype=np.float64, usecols=range(n_columns))
    return table.to_numpy()


_TIMESTEP = b"ITEM: TIMESTEP"


def read_file(path: Path) -> Iterator[Frame]:
    """Yield the frames of one dump file in file order.

    The file is memory-mapped and split at its ITEM lines, so no Python loop
    runs over atom lines; only one frame's array is held at a time.
    """
    if path.stat().st_size == 0:
        return
    with open(path, "rb") as handle, mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ) as data:
        start = data.find(_TIMESTEP)
        if start != 0 and data[:start].strip():
            raise DumpFormatError(f"{path}: expected {_TIMESTEP.decode()!r} at the start")
        while start != -1:
            header = data.find(b"ITEM: ATOMS", start)
            body = data.find(b"\n", header) + 1
            end = data.find(_TIMESTEP, body)
            lines = data[start:body].decode().splitlines()
            try:
                tags = [lines[0], lines[2], lines[4]]
                if tags[1] != "ITEM: NUMBER OF ATOMS" or not tags[2].startswith("ITEM: BOX BOUNDS") or header < 0:
                    raise ValueError
                step, n_atoms = int(lines[1]), int(lines[3])
                box = np.array([[float(v) for v in line.split()[:2]] for line in lines[5:8]])
            except (ValueError, IndexError):
                raise DumpFormatError(f"{path}: malformed frame header at byte {start}: {lines[:9]}") from None
            columns = tuple(lines[8].split()[2:])
            if end == -1 and n_atoms and data[-1:] != b"\n":
                raise DumpFormatError(f"{path}, step {step}: ends inside a line (cut while it was written)")
            block = memoryview(data)[body : end if end != -1 else len(data)]
            values = _parse_block(block, len(columns)) if n_atoms else np.empty((0, len(columns)))
            block.release()
            if values.shape != (n_atoms, len(columns)):
                raise DumpFormatError(
                    f"{path}, step {step}: {values.shape} values for {n_atoms} atoms x {len(columns)} columns"
                )
            yield Frame(step, box, columns, values)
            start = end


_NUMBER = re.compile(r"(\d+)")


def _natural_key(path: Path) -> tuple:
    return tuple(int(part) if part.isdigit() else part for part in _NUMBER.split(path.name))


def dump_files(source: Path | str, pattern: str = "dump*") -> list[Path]:
    """The dump files of a folder (natural order: dump.100 before dump.1000), or a single file."""
    source = Path(source)
    if source.is_file():
        return [source]
    files = sorted((p for p in source.glob(pattern) if p.is_file()), key=_natural_key)
    if not files:
        raise MissingFileError(f"no dump files matching {pattern!r} in {source}", path=source)
    return files


def read_frames(
    sources: Path | str | Iterable[Path], pattern: str = "dump*", on_torn: Callable[[str], None] | None = None
) -> Iterator[Frame]:
    """Yield frames from a file, a folder of per-frame files (matching `pattern`), or a list of files.

    A frame written twice (a resumed run repeats the step it restarted from)
    is yielded once, the later copy winning. With `on_torn`, a file that is empty
    or whose frame is incomplete (LIGGGHTS was writing it when the run was
    killed, ran out of disk, or it still runs: the last file; or a resumed run
    was rewriting it) is skipped from that frame on, and `on_torn` gets a line
    saying which file and why; without `on_torn` it is a DumpFormatError.
    """
    files = dump_files(sources, pattern) if isinstance(sources, (str, Path)) else list(sources)
    pending: Frame | None = None
    for path in files:
        frames = _complete_frames(path, on_torn) if on_torn is not None else read_file(path)
        for frame in frames:
            if pending is not None and frame.step < pending.step:
                raise DumpFormatError(f"{path}: step {frame.step} goes back in time after {pending.step}")
            if pending is not None and frame.step > pending.step:
                yield pending
            pending = frame
    if pending is not None:
        yield pending


def _complete_frames(path: Path, on_torn: Callable[[str], None]) -> Iterator[Frame]:
    """read_file's frames up to the first incomplete one (or none of an empty file), which on_torn hears of."""
    try:
        if path.stat().st_size == 0:
            raise DumpFormatError(f"{path}: empty")
        yield from read_file(path)
    except DumpFormatError as error:
        on_torn(f"skipped the incomplete dump {path.name}: {error}")
