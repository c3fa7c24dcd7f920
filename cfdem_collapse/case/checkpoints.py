"""The coupled engines' checkpoints: which CFD time and which DEM restart a resumed run starts from.

At every write time t both coupled engines write the fluid's fields into ``CFD/<t>/`` (a decomposed
cfdemSolverPiso run: ``CFD/processor<i>/<t>/``) and a DEM checkpoint
``DEM/post/restart/liggghts.restartCFDEM_<t>``, the name CFDEMcoupling's writeLiggghts gives it with
``overwrite off`` (liggghtsCommandModel::addTimeStamp: the time printed with %f). A write time is a
resume point once both are whole:

* the built-in coupler writes each under a ``.part`` name and renames it (atomic), the fields first;
  whatever moment it is killed at, each is whole or absent;
* cfdemSolverPiso writes them in place, within its time step t (the checkpoint in the coupling, the
  fields at the step's end), so both are whole once its log has the next step's ``Time =`` line: the
  ``horizon`` below.

A resumed run starts from the newest resume point (`prepare_resume`): the fluid from its fields,
LIGGGHTS from its checkpoint, linked to ``liggghts.restartCFDEM`` (what the release script reads on
resume). The outputs of later times that the killed run left (a time folder whose checkpoint it did
not reach, or one it was writing; the frames after t; ``.part`` leftovers) are moved to
``archive/<UTC time>/`` first, since the resumed run writes those times again. The built-in coupler
keeps its newest two checkpoints; cfdemSolverPiso keeps every one.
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
    "archive_folder",
    "checkpoint_at",
    "link_checkpoint",
    "prepare_resume",
    "superseded_checkpoints",
    "resume_point",
    "frames_after",
    "set_aside",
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
    fields: Path  #: CFD/<t>/ (or CFD/processor0/<t>/)
    checkpoint: Path  #: DEM/post/restart/liggghts.restartCFDEM_<t>


def _times(case: Path) -> dict[float, list[Path]]:
    """Each write time's folders: CFD/<t>/ and CFD/processor<i>/<t>/."""
    cfd = paths.CasePaths(case).cfd
    found: dict[float, list[Path]] = {}
    for place in [cfd, *sorted(cfd.glob("processor[0-9]*"))] if cfd.is_dir() else []:
        for folder in place.iterdir():
            try:
                t = float(folder.name)
            except ValueError:
                continue
            if t > 0 and folder.is_dir():
                found.setdefault(t, []).append(folder)
    return found


def resume_point(case: Path, horizon: float | None = None) -> ResumePoint | None:
    """The newest write time whose fluid fields (every folder of it) and DEM checkpoint are whole (None: none).

    ``horizon``: the time of the last ``Time =`` line of a cfdemSolverPiso run's logs; only earlier write
    times count (the module docstring)."""
    for t, folders in sorted(_times(case).items(), reverse=True):
        if horizon is not None and not t < horizon:
            continue
        checkpoint = case / checkpoint_at(t)
        if checkpoint.is_file() and all((folder / "U").is_file() for folder in folders):
            return ResumePoint(t, folders[0], checkpoint)
    return None


def set_aside_after(case: Path, t: float, dem_dt: float) -> list[Path]:
    """Move the time folders, checkpoints and frames after t, and every ``.part`` leftover, to
    archive/<UTC time>/ (``dem_dt``: the DEM time step, which numbers the frames). Returns where they went."""
    later = [folder for time, folders in _times(case).items() if time > t for folder in folders]
    later += paths.CasePaths(case).restart_dir.glob(f"{paths.CFDEM_CHECKPOINT.name}_*{PART}")
    last = _stamp(checkpoint_at(t))
    later += [f for f in _whole_checkpoints(case) if _stamp(f) > last]
    later += paths.CasePaths(case).cfd.glob(f".*{PART}")
    return set_aside(case, later + frames_after(case, round(t / dem_dt)))


def _whole_checkpoints(case: Path) -> list[Path]:
    """The case's checkpoints under their final names, oldest first."""
    return sorted(paths.CasePaths(case).restart_dir.glob(f"{paths.CFDEM_CHECKPOINT.name}_*[0-9]"), key=_stamp)


def frames_after(case: Path, step: int) -> list[Path]:
    """The LIGGGHTS dump files of the frames after DEM step `step` (dump.<step>.liggghts)."""
    return [f for f in paths.CasePaths(case).dumps.glob(paths.DUMP_PATTERN) if paths.output_step(f) > step]


def archive_folder(case: Path) -> Path:
    """archive/<UTC time>/ of the case: where outputs it would otherwise overwrite go (nothing is deleted)."""
    return paths.CasePaths(case).archive / datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")


def set_aside(case: Path, outputs: list[Path], folder: Path | None = None) -> list[Path]:
    """Move outputs of the case into `folder` (default: a new `archive_folder`) under their paths in the case;
    returns where they went.

    What a resumed run writes again goes there first, so that a kill while it is written again loses no
    whole file, and nothing is overwritten."""
    folder = folder or archive_folder(case)
    moved = []
    for src in outputs:
        dst = folder / src.relative_to(case)
        dst.parent.mkdir(parents=True, exist_ok=True)
        src.rename(dst)
        moved.append(dst)
    return moved


def _stamp(checkpoint: Path) -> float:
    """The time in a checkpoint's name (rounded to 1e-6 s by %f: compare stamps with stamps, not with times)."""
    return float(checkpoint.name.rsplit("_", 1)[1])


def prepare_resume(case: Path, dem_dt: float, horizon: float | None = None) -> tuple[ResumePoint, list[Path]] | None:
    """The newest resume point, with the later outputs set aside and its checkpoint linked for the release
    script; and where the set-aside outputs went (None: nothing to resume from)."""
    point = resume_point(case, horizon)
    if point is None:
        return None
    moved = set_aside_after(case, point.time, dem_dt)
    link_checkpoint(case, point)
    return point, moved


def link_checkpoint(case: Path, point: ResumePoint) -> None:
    """Make ``liggghts.restartCFDEM`` (what the release script reads on resume) the point's checkpoint."""
    target = paths.CasePaths(case).cfdem_checkpoint
    link = target.with_name(target.name + PART)
    link.unlink(missing_ok=True)
    os.link(point.checkpoint, link)
    os.replace(link, target)


def superseded_checkpoints(case: Path) -> list[Path]:
    """The whole checkpoints but the newest `KEEP` (removed once a newer one is whole)."""
    return _whole_checkpoints(case)[:-KEEP]
