"""The built-in coupler's checkpoints: which CFD time and which DEM restart a resumed run starts from.

At every write time t the coupler writes the fluid's fields into ``CFD/.<t>.part/`` and renames the
folder to ``CFD/<t>/``, then LIGGGHTS writes ``liggghts.restartCFDEM_<t>.part`` and that is renamed to
``DEM/post/restart/liggghts.restartCFDEM_<t>`` (the name CFDEMcoupling's writeLiggghts gives a
checkpoint with ``overwrite off``: liggghtsCommandModel::addTimeStamp, the time printed with %f).
A rename is atomic, so whatever moment a run is killed at, each of the two is either whole or
absent, and a write time is a resume point once both are there. A resumed run starts from the newest
one: the fluid from its U, LIGGGHTS from its restart (linked to ``liggghts.restartCFDEM``, which the
release script reads on resume); the outputs of later times that the killed run left (a time folder
whose checkpoint it did not reach, older ``.part`` leftovers) are moved to ``archive/<UTC time>/``
first, since the resumed run writes those times again. Of the checkpoints, the newest two are kept.
"""

from __future__ import annotations

import os
from datetime import UTC, datetime
from pathlib import Path
from typing import NamedTuple

from cfdem_collapse.case import paths

__all__ = [
    "PART",
    "ResumePoint",
    "checkpoint_at",
    "link_checkpoint",
    "superseded_checkpoints",
    "resume_point",
    "set_aside_after",
    "time_name",
]

#: Suffix of an output being written (renamed away once whole).
PART = ".part"
#: Whole checkpoints kept: the newest and the one before it (a resumed run may need the one before
#: when the newest time folder was set aside).
KEEP = 2


def time_name(t: float) -> str:
    """The name of the CFD time folder of time t [s] (10 significant digits)."""
    return f"{t:.10g}"


def checkpoint_at(t: float) -> Path:
    """The DEM checkpoint of CFD time t, relative to the case: writeLiggghts' ``overwrite off`` name."""
    return paths.RESTART_DIR / f"{paths.CFDEM_CHECKPOINT.name}_{t:f}"


class ResumePoint(NamedTuple):
    """A write time with both its fluid fields and its DEM checkpoint."""

    time: float  #: s
    fields: Path  #: CFD/<t>/
    checkpoint: Path  #: DEM/post/restart/liggghts.restartCFDEM_<t>


def _times(case: Path) -> dict[float, Path]:
    found: dict[float, Path] = {}
    cfd = paths.CasePaths(case).cfd
    for folder in cfd.iterdir() if cfd.is_dir() else []:
        try:
            t = float(folder.name)
        except ValueError:
            continue
        if t > 0 and folder.is_dir():
            found[t] = folder
    return found


def resume_point(case: Path) -> ResumePoint | None:
    """The newest write time of the case whose fluid fields and DEM checkpoint are both whole (None: none)."""
    for t, folder in sorted(_times(case).items(), reverse=True):
        checkpoint = case / checkpoint_at(t)
        if checkpoint.is_file() and (folder / "U").is_file():
            return ResumePoint(t, folder, checkpoint)
    return None


def set_aside_after(case: Path, t: float) -> list[Path]:
    """Move the time folders and checkpoints after t, and every ``.part`` leftover, to archive/<UTC time>/.

    Returns where they went (nothing is deleted)."""
    later = [folder for time, folder in _times(case).items() if time > t]
    restart_dir = paths.CasePaths(case).restart_dir
    later += [f for f in restart_dir.glob(f"{paths.CFDEM_CHECKPOINT.name}_*") if f.name.endswith(PART)]
    last = _stamp(checkpoint_at(t))
    later += [f for f in restart_dir.glob(f"{paths.CFDEM_CHECKPOINT.name}_*[0-9]") if _stamp(f) > last]
    later += list(paths.CasePaths(case).cfd.glob(f".*{PART}"))
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    moved = []
    for src in later:
        dst = paths.CasePaths(case).archive / stamp / src.relative_to(case)
        dst.parent.mkdir(parents=True, exist_ok=True)
        src.rename(dst)
        moved.append(dst)
    return moved


def _stamp(checkpoint: Path) -> float:
    """The time in a checkpoint's name (rounded to 1e-6 s by %f: compare stamps with stamps, not with times)."""
    return float(checkpoint.name.rsplit("_", 1)[1])


def link_checkpoint(case: Path, point: ResumePoint) -> None:
    """Make ``liggghts.restartCFDEM`` (what the release script reads on resume) the point's checkpoint."""
    target = paths.CasePaths(case).cfdem_checkpoint
    link = target.with_name(target.name + PART)
    link.unlink(missing_ok=True)
    os.link(point.checkpoint, link)
    os.replace(link, target)


def superseded_checkpoints(case: Path) -> list[Path]:
    """The whole checkpoints but the newest `KEEP` (removed once a newer one is whole)."""
    restart_dir = paths.CasePaths(case).restart_dir
    whole = sorted(restart_dir.glob(f"{paths.CFDEM_CHECKPOINT.name}_*[0-9]"), key=_stamp)
    return whole[:-KEEP]
