"""Streaming reader for LIGGGHTS / LAMMPS text dumps (`dump custom`).

A dump is a sequence of frames, each

    ITEM: TIMESTEP / <step> / ITEM: NUMBER OF ATOMS / <n> /
    ITEM: BOX BOUNDS <flags> / 3 lines / ITEM: ATOMS <names...> / n lines

in one file or in one file per frame. Columns are found by the header's names,
so any column order works. Frames are yielded one at a time (memory stays at
one frame). The numeric block of a frame is parsed by numpy's C text parser
(`np.fromstring(..., sep=" ")`): no library reads this format as a stream of
frames (pandas.read_csv needs the header lines stripped first; see
benchmarks/bench_dump_reader.py for the measured ratio).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np


class DumpFormatError(ValueError):
    """A dump file that does not follow the `dump custom` layout."""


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


def _expect(stream: Iterator[bytes], tag: bytes, path: Path) -> bytes:
    line = next(stream, b"")
    if not line.startswith(tag):
        raise DumpFormatError(f"{path}: expected {tag.decode()!r}, found {line[:60]!r}")
    return line


def read_file(path: Path) -> Iterator[Frame]:
    """Yield the frames of one dump file in file order."""
    with open(path, "rb") as handle:
        lines = iter(handle)
        for first in lines:
            if not first.strip():
                continue
            if not first.startswith(b"ITEM: TIMESTEP"):
                raise DumpFormatError(f"{path}: expected 'ITEM: TIMESTEP', found {first[:60]!r}")
            step = int(next(lines))
            _expect(lines, b"ITEM: NUMBER OF ATOMS", path)
            n_atoms = int(next(lines))
            _expect(lines, b"ITEM: BOX BOUNDS", path)
            box = np.array([[float(v) for v in next(lines).split()[:2]] for _ in range(3)])
            columns = tuple(_expect(lines, b"ITEM: ATOMS", path).decode().split()[2:])
            block = b"".join(next(lines) for _ in range(n_atoms))
            values = np.fromstring(block, sep=" ") if n_atoms else np.empty(0)  # noqa: NPY201 (text mode is supported)
            if values.size != n_atoms * len(columns):
                raise DumpFormatError(
                    f"{path}, step {step}: {values.size} values for {n_atoms} atoms x {len(columns)} columns"
                )
            yield Frame(step, box, columns, values.reshape(n_atoms, len(columns)))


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
        raise FileNotFoundError(f"no dump files matching {pattern!r} in {source}")
    return files


def read_frames(sources: Path | str | Iterable[Path]) -> Iterator[Frame]:
    """Yield frames from a file, a folder of per-frame files, or a list of files, ordered by step.

    A frame written twice (a resumed run repeats the step it restarted from)
    is yielded once, the later copy winning.
    """
    files = dump_files(sources) if isinstance(sources, (str, Path)) else list(sources)
    pending: Frame | None = None
    for path in files:
        for frame in read_file(path):
            if pending is not None and frame.step < pending.step:
                raise DumpFormatError(f"{path}: step {frame.step} goes back in time after {pending.step}")
            if pending is not None and frame.step > pending.step:
                yield pending
            pending = frame
    if pending is not None:
        yield pending
