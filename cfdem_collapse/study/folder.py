"""A study folder and the state of its members.

    <study>/study.toml          the spec as given (a different spec is refused: choose another --out)
    <study>/members.json        the members' ids, values and errors (execute.write_index)
    <study>/members/<id>/       ordinary case folders (`collapse run/analyze` work on them unchanged)
    <study>/logs/<id>.log       what `collapse run` and `collapse analyze` printed for the member
    <study>/logs/<id>.claim     who runs the member now: {"executor": "local", "host", "pid"} or
                                {"executor": "slurm", "job": "<array job>_<task>"}
    <study>/study.csv, .parquet one row per member (collect.py); figures/ (figures.py)

A member's state comes from its manifest.json and post/series.csv only, plus
the claim: a manifest that says "running" while nobody who claimed it is
alive (a killed study, a Slurm job ended by its time limit) is interrupted,
unless the case's own run lock (run/lock.py) shows its `collapse run` still
going on this host: a study process killed outright (SIGKILL) leaves its
members' runs going, and such a member is orphaned (the next `study run`
waits for the run instead of starting it again).
"""

from __future__ import annotations

import json
import os
import platform
import re
import sys
import threading
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

from cfdem_collapse.case.checkpoints import resume_point
from cfdem_collapse.case.paths import MANIFEST, CasePaths
from cfdem_collapse.case.render import render_case
from cfdem_collapse.errors import StudyError
from cfdem_collapse.output.packing_log import packing_attempts
from cfdem_collapse.run.engines import latest_restart, solver_horizon
from cfdem_collapse.run.lock import live_holder
from cfdem_collapse.study.members import Member
from cfdem_collapse.study.spec import ENGINE_AXIS, StudySpec

__all__ = [
    "INDEX",
    "MemberState",
    "PROFILES",
    "SERIES",
    "SPEC",
    "State",
    "claim_key",
    "claim_path",
    "collapse_exe",
    "finished_run",
    "last_progress",
    "local_claim_alive",
    "log_path",
    "member_commands",
    "member_dir",
    "member_state",
    "percent",
    "prepare",
    "progress_fraction",
    "read_claim",
    "read_manifest",
    "release_claim",
    "resumable",
    "write_claim",
]

SPEC = "study.toml"
INDEX = "members.json"
SERIES = Path("post/series.csv")
PROFILES = Path("post/profiles.csv")
_PROGRESS = re.compile(r"^(\w+): t = ([-+0-9.eE]+) / ([-+0-9.eE]+) s \((\d+)%")


class State(StrEnum):
    """Where a member stands (`study status`)."""

    PENDING = "pending"  # not started
    QUEUED = "queued"  # submitted to Slurm, not started
    RUNNING = "running"
    ORPHANED = "orphaned"  # its run goes on, the study process that started it is gone
    INTERRUPTED = "interrupted"  # stopped before its end: resumes on the next `study run`
    FAILED = "failed"  # a solver or the analysis failed: see its log; runs again on the next `study run`
    INVALID = "invalid"  # its scene is invalid: never runs
    FINISHED = "finished"  # run and analysed (post/series.csv)


@dataclass(frozen=True)
class MemberState:
    """A member, its state, and why (note) and how far (progress)."""

    member: Member
    state: State
    note: str = ""
    progress: str = ""
    wall_time: float | None = None


def member_dir(study: Path, member_id: str) -> Path:
    """The member's case folder: <study>/members/<id>."""
    return study / "members" / member_id


def log_path(study: Path, member_id: str) -> Path:
    """The log of the member's `collapse run`: <study>/logs/<id>.log."""
    return study / "logs" / f"{member_id}.log"


def claim_path(study: Path, member_id: str) -> Path:
    """The file that says who runs the member (a local process or a Slurm job): <study>/logs/<id>.claim."""
    return study / "logs" / f"{member_id}.claim"


def write_claim(study: Path, member_id: str, **claim: Any) -> None:
    """Write the claim whole or not at all (a private file renamed over it): the study's threads read every
    member's claim while others write theirs, and a half-written file is not JSON."""
    path = claim_path(study, member_id)
    private = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}")
    private.write_text(json.dumps(claim))
    os.replace(private, path)


def release_claim(study: Path, member_id: str) -> None:
    """Remove the member's claim (its run ended)."""
    claim_path(study, member_id).unlink(missing_ok=True)


def read_claim(study: Path, member_id: str) -> dict[str, Any]:
    """The member's claim, {} if it has none."""
    try:
        return dict(json.loads(claim_path(study, member_id).read_text()))
    except FileNotFoundError:  # never claimed, or released meanwhile
        return {}


def local_claim_alive(claim: dict[str, Any]) -> bool:
    """A local claim is alive while its process exists on this host."""
    if claim.get("host") != platform.node():
        return False
    try:
        os.kill(int(claim["pid"]), 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def prepare(spec: StudySpec, study: Path, members: list[Member]) -> None:
    """Create the study folder (or check that it holds this spec) and render every valid member.

    A member folder that holds a different scene is refused by render_case (FileExistsError), never
    overwritten.
    """
    spec_file = study / SPEC
    if spec_file.exists() and spec_file.read_text() != spec.text:
        raise StudyError(f"{study} holds a different study ({spec_file}); choose another --out")
    (study / "logs").mkdir(parents=True, exist_ok=True)
    (study / "members").mkdir(exist_ok=True)
    if not spec_file.exists():
        spec_file.write_text(spec.text)
    for member in members:
        if member.scene is not None:
            render_case(member.scene, member_dir(study, member.id))


def read_manifest(case: Path) -> dict[str, Any]:
    """A case's manifest.json, {} before its first run."""
    path = case / MANIFEST
    return json.loads(path.read_text()) if path.exists() else {}


def last_progress(log: Path) -> str:
    """'release 40%' from the last progress line `collapse run` printed to the member's log."""
    if not log.exists():
        return ""
    with open(log, "rb") as stream:
        stream.seek(max(0, log.stat().st_size - 4096))
        lines = stream.read().decode(errors="replace").splitlines()
    for line in reversed(lines):
        if match := _PROGRESS.match(line):
            return f"{match.group(1)} {match.group(4)}%"
        if line.startswith("== ") and " analyze " in line:  # the executors' header before each command
            return "analyze 0%"
    return ""


def percent(progress: str) -> float:
    """40.0 from 'release 40%' (last_progress); 0 when there is no progress yet."""
    return float(progress.rsplit(" ", 1)[1].rstrip("%")) if progress else 0.0


def progress_fraction(text: str, manifest: dict[str, Any]) -> float:
    """Rough fraction done of a running member, for the overall ETA: the ended commands plus the current
    one's percentage, over that plus one more (the run's stages are not known to the study)."""
    ended = sum("exit_status" in c for c in manifest.get("commands", []))
    return min(0.95, (ended + percent(text) / 100) / (ended + 2))


def finished_run(case: Path, manifest: dict[str, Any]) -> bool:
    """The case's run ended and was analysed: its manifest says finished and post/series.csv exists."""
    return manifest.get("status") == "finished" and (case / SERIES).exists()


def member_state(study: Path, member: Member, alive: dict[str, str]) -> MemberState:
    """State of one member; `alive` maps the claims that still run (claim_key) to their scheduler state."""
    if member.scene is None:
        return MemberState(member, State.INVALID, member.error or "")
    case = member_dir(study, member.id)
    manifest = read_manifest(case)
    status, wall = manifest.get("status"), manifest.get("wall_time")
    claim = read_claim(study, member.id)
    key = claim_key(claim)
    running = key in alive
    if finished_run(case, manifest) and not running:
        return MemberState(member, State.FINISHED, wall_time=wall)
    if running:
        if alive[key] == "PENDING":
            return MemberState(member, State.QUEUED, f"job {claim['job']}")
        return MemberState(member, State.RUNNING, progress=last_progress(log_path(study, member.id)))
    note = f"see {log_path(study, member.id)}"
    if status == "running" and (holder := live_holder(case)) is not None:
        return MemberState(
            member,
            State.ORPHANED,
            f"its run (pid {holder['pid']}, since {holder.get('started', '?')}) goes on without the study "
            f"that started it; {note}",
            progress=last_progress(log_path(study, member.id)),
        )
    if status == "finished":
        return MemberState(member, State.FAILED, f"run finished but not analysed; {note}", wall_time=wall)
    if status == "failed":
        return MemberState(member, State.FAILED, note)
    if status in ("running", "interrupted"):
        ended = claim.get("ended", "")
        return MemberState(member, State.INTERRUPTED, f"{ended}; {note}" if ended else note)
    return MemberState(member, State.PENDING)


def claim_key(claim: dict[str, Any]) -> str:
    """What identifies the claim's runner: slurm:<job> or local:<host>:<pid> ("" for neither)."""
    if claim.get("executor") == "slurm":
        return f"slurm:{claim['job']}"
    if claim.get("executor") == "local":
        return f"local:{claim['host']}:{claim['pid']}"
    return ""


def resumable(case: Path) -> bool:
    """Whether `collapse run --resume` has a checkpoint to continue from: a DEM-only run's restart, a coupled
    run's write time with its checkpoint (for cfdemSolverPiso one its log has passed), a settling packing's, or a
    solid-fraction search's finished attempts."""
    return (
        latest_restart(case) is not None
        or resume_point(case, solver_horizon(case)) is not None
        or CasePaths(case).packing_checkpoint.exists()
        or bool(packing_attempts(case))  # a search for a solid fraction goes on with its next attempt
    )


def member_commands(study: Path, state: MemberState, engine: str, force: bool) -> list[list[str]]:
    """The `collapse` command lines that bring a member to finished (run, then analyse).

    A fresh member runs plainly; an interrupted one resumes from its checkpoint when it has one; a failed one,
    or an interrupted one without a checkpoint, starts over with --force (the runner moves the old outputs
    to archive/, nothing is deleted); a finished one runs again only with force, and a finished run that
    was not analysed is only analysed. Every member runs on its scene's numerics.n_procs MPI ranks.
    """
    member = state.member
    assert member.scene is not None
    case = member_dir(study, member.id)
    analyze = [collapse_exe(), "analyze", str(case)]
    engine = str(member.values.get(ENGINE_AXIS, engine))  # a member's own engine (an axis) wins
    run = [collapse_exe(), "run", str(case), "--engine", engine, "--np", str(member.scene.numerics.n_procs)]
    status = read_manifest(case).get("status")
    if state.state is State.FAILED and status == "finished" and not force:
        return [analyze]
    if state.state is State.FINISHED:
        if not force:
            return []
        run.append("--force")
    elif state.state is State.INTERRUPTED and resumable(case):
        run.append("--resume")
    elif status is not None:
        run.append("--force")
    return [run, analyze]


def collapse_exe() -> str:
    """The `collapse` script of this Python environment (members run the same version as the study)."""
    return str(Path(sys.executable).with_name("collapse"))
