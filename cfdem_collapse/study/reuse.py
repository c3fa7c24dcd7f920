"""Reuse finished runs of other studies: a member whose run another study already made is copied, not run.

Studies overlap: J19's reference settings (FM and IM at h_i = 30 d_p, J19's E) are the accuracy-cost
references, the stiff members of the stiffness study and points of the regime-signature study, and each of
them costs up to an hour. `collapse study run SPEC --reuse OTHER_STUDY` copies such a run into this study.

A source member matches when the run its manifest records is the one this member would make: the same
scene (every field but the name, which is the member id of its own study; a field the toolkit gained since
the run was made counts with its default, which keeps what the toolkit did before), the same DEM step, step count
and end time (so a change of the toolkit's defaults does not pass for the same run), the same engine
choice in both studies, and, for a member with an engine of its own (the `engine` axis), a run of that
engine. The run's outputs are copied, not linked (the two studies stay independent:
analysing one never rewrites the other); the member keeps its own rendered inputs. Its manifest says where
the run was made (`reused_from`), and its costs stay those of the run that made it. Only a member that has
not started (no manifest) is filled. On the local executor a member whose scene a source study is running
right now waits for that run when its turn comes (execute.py), and is copied if it finishes.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cfdem_collapse.errors import SceneError, StudyError
from cfdem_collapse.scene.definition import Scene
from cfdem_collapse.study.folder import (
    INDEX,
    MemberState,
    State,
    finished_run,
    log_path,
    member_dir,
    read_manifest,
)
from cfdem_collapse.study.members import Member
from cfdem_collapse.study.spec import ENGINE_AXIS

__all__ = ["Source", "check_sources", "copy_in", "find_sources", "same_scene"]


@dataclass(frozen=True)
class Source:
    """A finished member of another study that can stand for a member of this one."""

    study: Path
    member_id: str

    @property
    def case(self) -> Path:
        return member_dir(self.study, self.member_id)


def same_scene(a: Scene, b: Scene, *, but: tuple[str, ...] = ()) -> bool:
    """The same scene but for the name (each study names its members after itself) and the dotted fields
    `but` (e.g. "numerics.n_procs": the same physics run on another number of ranks)."""
    first, second = a.to_dict(), b.to_dict()
    for fields in (first, second):
        fields.pop("name", None)
        for dotted in but:
            section, _, key = dotted.partition(".")
            fields.get(section, {}).pop(key, None)
    return first == second


def _same_run(manifest: dict[str, Any], member: Member) -> bool:
    scene = member.scene
    assert scene is not None
    try:  # read back as a Scene: a field added since the run was made takes its default, which is the old behaviour
        recorded = Scene.from_dict(manifest.get("scene", {}))
    except SceneError:
        return False
    engine = member.values.get(ENGINE_AXIS)  # a member's own engine (an axis): the run must have used it
    return (
        same_scene(recorded, scene)
        and engine in (None, "auto", manifest.get("engine"))
        and manifest.get("n_steps") == scene.n_steps
        and manifest.get("dt") == scene.dt
        and manifest.get("end_time") == scene.end_time
    )


def _finished_members(study: Path) -> list[tuple[str, dict[str, Any]]]:
    index = json.loads((study / INDEX).read_text())
    out = []
    for entry in index["members"]:
        case = member_dir(study, entry["id"])
        manifest = read_manifest(case)
        if finished_run(case, manifest):
            out.append((entry["id"], manifest))
    return out


def check_sources(sources: list[Path], engine: str) -> None:
    """Each --reuse folder must be a study folder whose members ran on the same engine choice."""
    for source in sources:
        index = source / INDEX
        if not index.exists():
            raise StudyError(f"--reuse {source}: not a study folder (no {INDEX})")
        theirs = json.loads(index.read_text()).get("engine")
        if theirs != engine:
            raise StudyError(f"--reuse {source}: its members ran with engine {theirs!r}, this study's is {engine!r}")


def find_sources(current: list[MemberState], sources: list[Path]) -> dict[str, Source]:
    """For each member that has not started, a finished run of the source studies that is the same run."""
    candidates = [(study, ident, manifest) for study in sources for ident, manifest in _finished_members(study)]
    found: dict[str, Source] = {}
    for state in current:
        if state.state is not State.PENDING or state.member.scene is None:
            continue
        match = next((Source(s, i) for s, i, m in candidates if _same_run(m, state.member)), None)
        if match is not None:
            found[state.member.id] = match
    return found


def copy_in(study: Path, member_id: str, source: Source) -> None:
    """Copy the source run into the (rendered, never started) member folder, and its log.

    The run's outputs come from the source; the case's rendered inputs (scene.toml, scripts, dictionaries)
    stay the member's own: they are the source's but for the scene name in them, and a later `study run`
    checks them against the member's scene. The manifest keeps the scene as it ran.
    """
    target = member_dir(study, member_id)
    if read_manifest(target):
        raise StudyError(f"{target} has a run of its own: it is not replaced by {source.case}")
    staging = target.with_name(f".{member_id}.reusing")
    shutil.rmtree(staging, ignore_errors=True)  # a copy that an interrupted earlier attempt left half done
    shutil.copytree(source.case, staging, symlinks=True)
    manifest_file = staging / "manifest.json"
    manifest = json.loads(manifest_file.read_text())
    manifest.setdefault("reused_from", str(source.case.resolve()))  # a copy of a copy names the run itself
    manifest_file.write_text(json.dumps(manifest, indent=2))
    shutil.copytree(target, staging, symlinks=True, dirs_exist_ok=True)  # the member's rendered inputs win
    shutil.rmtree(target)  # only the rendered case files, which the copy now holds
    staging.rename(target)
    source_log = log_path(source.study, source.member_id)
    if source_log.exists():
        shutil.copyfile(source_log, log_path(study, member_id))
