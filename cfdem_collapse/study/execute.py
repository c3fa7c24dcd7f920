"""Run a study: prepare its folder, pick the members that are not finished, run them on an executor,
show progress, and write study.csv/parquet at the end.

Idempotent: a finished member is not run again (unless force), an interrupted
one resumes, a failed one starts over (its old outputs archived by the
runner), an invalid one is listed with its error, and a member that a live
process or Slurm job already runs is left to it; one whose run outlived the
study that started it (orphaned) is waited for when its turn comes (local
executor), then brought to finished like the others.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, Progress, TaskID, TextColumn, TimeRemainingColumn

from cfdem_collapse.case.paths import require_folder
from cfdem_collapse.errors import StudyError
from cfdem_collapse.files import write_text
from cfdem_collapse.scene.definition import Scene
from cfdem_collapse.study import slurm
from cfdem_collapse.study.collect import study_table, write_table
from cfdem_collapse.study.folder import (
    INDEX,
    SPEC,
    MemberState,
    State,
    claim_key,
    local_claim_alive,
    member_commands,
    member_dir,
    member_state,
    percent,
    prepare,
    progress_fraction,
    read_claim,
    read_manifest,
)
from cfdem_collapse.study.local import LocalExecutor, Task, check_jobs, default_jobs
from cfdem_collapse.study.members import Member, expand
from cfdem_collapse.study.reuse import Source, check_sources, copy_in, find_sources, same_scene
from cfdem_collapse.study.spec import StudySpec

__all__ = [
    "Executor",
    "REUSE_POLL",
    "SLURM_POLL",
    "Study",
    "StudyOptions",
    "StudyProgress",
    "failures",
    "member_now",
    "open_study",
    "run_study",
    "running_source",
    "spec_hint",
    "states",
    "write_index",
]


class Executor(StrEnum):
    """Where a study's members run: this machine's pool or a Slurm cluster."""

    LOCAL = "local"
    SLURM = "slurm"


#: Seconds between two looks at the Slurm queue while waiting for a study's jobs.
SLURM_POLL = 2.0
#: Seconds between two looks at a run another study is making, which a member waits for (--reuse, local).
REUSE_POLL = 2.0
_ACTIVE = (State.RUNNING, State.QUEUED)


@dataclass(frozen=True)
class Study:
    """An opened study folder: its spec's members and reference, from members.json."""

    path: Path
    name: str
    members: list[Member]
    reference: str | None
    engine: str


def write_index(spec: StudySpec, path: Path, members: list[Member]) -> None:
    """members.json: ids, values and errors of the members (their scenes are in members/<id>/scene.toml)."""
    reference = spec.reference or next((m.id for m in members if m.scene is not None), None)
    index = {
        "name": spec.name,
        "reference": reference,
        "engine": spec.engine,
        "members": [{"id": m.id, "values": m.values, "error": m.error} for m in members],
    }
    write_text(path / INDEX, json.dumps(index, indent=2))


def open_study(path: Path) -> Study:
    """Open a study folder that `study run` prepared."""
    index_file = path / INDEX
    if not index_file.exists():
        raise StudyError(f"{path} is not a study folder (no {INDEX}): create it with `collapse study run SPEC.toml`")
    index = json.loads(index_file.read_text())
    members = []
    for m in index["members"]:
        scene = None if m["error"] else Scene.load(member_dir(path, m["id"]) / "scene.toml")
        members.append(Member(m["id"], m["values"], scene, m["error"]))
    return Study(path, index["name"], members=members, reference=index["reference"], engine=index["engine"])


def states(study: Study) -> list[MemberState]:
    """Every member's state; Slurm is asked (squeue, then sacct for ended jobs) only if a member has a job."""
    claims = {m.id: read_claim(study.path, m.id) for m in study.members}
    alive = {claim_key(c): "local" for c in claims.values() if c.get("executor") == "local" and local_claim_alive(c)}
    if any(c.get("executor") == "slurm" for c in claims.values()):
        alive.update(slurm.queue())
    result = [member_state(study.path, m, alive) for m in study.members]
    ended = [
        claims[s.member.id]["job"] for s in result if s.state is State.INTERRUPTED and "job" in claims[s.member.id]
    ]
    finals = slurm.final_states(ended) if ended else {}
    out = []
    for s in result:
        claim = claims[s.member.id]
        if s.state is State.INTERRUPTED and claim.get("executor") == "slurm":
            how = finals.get(claim_key(claim), "state unknown: Slurm accounting is off")
            s = MemberState(s.member, s.state, f"Slurm job {claim['job']} ended ({how}); {s.note}")
        elif s.state is State.PENDING and claim.get("executor") == "slurm" and claim_key(claim) not in alive:
            output = slurm.task_output(study.path, claim["job"])
            s = MemberState(s.member, s.state, f"Slurm job {claim['job']} ended before the run started; see {output}")
        out.append(s)
    return out


def member_now(study: Study, member_id: str) -> MemberState:
    """One member's state as it stands now."""
    return next(s for s in states(study) if s.member.id == member_id)


def running_source(state: MemberState, sources: list[Path]) -> Source | None:
    """A member of the source studies that is running the member's scene right now."""
    if state.member.scene is None:
        return None
    for source in sources:
        for theirs in states(open_study(source)):
            scene = theirs.member.scene
            making = theirs.state in (State.RUNNING, State.ORPHANED)
            if making and scene is not None and same_scene(scene, state.member.scene):
                return Source(source, theirs.member.id)
    return None


class StudyProgress:
    """One bar for the whole study (members done / total, ETA) and one line per running member."""

    def __init__(self, console: Console, total: int, done: int, started: set[str]) -> None:
        self.console, self.started = console, started
        self.progress = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            TextColumn("{task.fields[note]}"),
            TimeRemainingColumn(),
            console=console,
            disable=not console.is_terminal,
        )
        self.overall = self.progress.add_task("members", total=total, completed=done, note=f"{done}/{total}")
        self.lines: dict[str, TaskID] = {}
        self.reported: set[str] = set()

    def __enter__(self) -> StudyProgress:
        self.progress.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self.progress.__exit__(None, None, None)

    def update(self, study: Study, current: list[MemberState]) -> None:
        finished = sum(s.state is State.FINISHED for s in current)
        partial = 0.0
        for s in current:
            key = s.member.id
            if s.state in (State.RUNNING, State.ORPHANED):
                manifest = read_manifest(member_dir(study.path, key))
                partial += progress_fraction(s.progress, manifest)
                if key not in self.lines:
                    self.lines[key] = self.progress.add_task(f"  {key}", total=100, note="starting")
                self.progress.update(self.lines[key], completed=percent(s.progress), note=s.progress or "starting")
            elif key in self.lines:
                self.progress.remove_task(self.lines.pop(key))
            ended = s.state in (State.FINISHED, State.FAILED, State.INTERRUPTED)
            if ended and key in self.started and key not in self.reported and key not in self.lines:
                self.reported.add(key)
                self.console.print(f"[{finished}/{len(current)}] {key}: {s.state.value}")
        note = f"{finished}/{len(current)} done, {len(self.lines)} running"
        self.progress.update(self.overall, completed=finished + partial, note=note)


def _tasks(study: Study, current: list[MemberState], force: bool) -> list[Task]:
    """The members to bring to finished, with their commands; an orphaned member's are known once its run ends
    (no commands yet: the local executor's `settle` finds them then)."""
    tasks = []
    for s in current:
        if s.state in (State.INVALID, *_ACTIVE) or s.member.scene is None:
            continue
        if s.state is State.ORPHANED:
            tasks.append(Task(s.member.id, [], s.member.scene.numerics.n_procs))
            continue
        commands = member_commands(study.path, s, study.engine, force)
        if commands:
            tasks.append(Task(s.member.id, commands, s.member.scene.numerics.n_procs))
    return tasks


@dataclass(frozen=True, kw_only=True)
class StudyOptions:
    """How `collapse study run` runs a study: on this machine (at most `jobs` members at once; None: cores /
    ranks per member) or on Slurm (`slurm`: sbatch's options; `wait` for the jobs), finished members again
    (force), only printing what it would do (dry_run), and the study folders whose finished runs of the same
    scenes are copied instead of run (reuse)."""

    executor: Executor = Executor.LOCAL
    jobs: int | None = None
    force: bool = False
    dry_run: bool = False
    slurm: slurm.SlurmOptions = field(default_factory=slurm.SlurmOptions)
    wait: bool = True
    reuse: tuple[Path, ...] = ()

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "executor", Executor(self.executor))
        except ValueError:
            raise StudyError(f"--executor {self.executor}: choose one of {'|'.join(Executor)}") from None


def run_study(
    spec: StudySpec, path: Path, options: StudyOptions | None = None, *, console: Console | None = None
) -> list[MemberState]:
    """Bring every member of the study to finished; returns the members' states at the end.

    A member that has not started and whose run a study in `reuse` already made is copied from there
    (reuse.py) instead of being run: those finished now, and, on the local executor, those that another
    study finishes before the member's turn comes, or while the member waits for it (when its turn comes
    and another study is running the same scene).
    """
    console = console or Console(stderr=True)
    options = options or StudyOptions()
    executor, force = options.executor, options.force
    if executor is Executor.SLURM:
        path = path.resolve()  # the job script runs elsewhere, in the study folder: every path in it is absolute
    require_folder(path)
    members = expand(spec)
    reuse = list(options.reuse)
    check_sources(reuse, spec.engine)
    if options.dry_run:
        study = Study(path, spec.name, members=members, reference=spec.reference, engine=spec.engine)
        current = states(study) if (path / INDEX).exists() else [_fresh(m) for m in members]
        copies = find_sources(current, reuse)
        for member_id, source in copies.items():
            console.print(f"{member_id}: copy the finished run {source.case}")
        for task in _tasks(study, current, force):
            if task.member_id in copies:
                continue
            what = " && ".join(" ".join(argv) for argv in task.commands) or "wait for its orphaned run, then finish it"
            console.print(f"{task.member_id}: {what}")
        return current
    prepare(spec, path, members)
    write_index(spec, path, members)
    study = open_study(path)
    current = states(study)
    for member_id, source in find_sources(current, reuse).items():
        copy_in(path, member_id, source)
        console.print(f"{member_id}: copied the finished run {source.case}")
    current = states(study)
    tasks = _tasks(study, current, force)
    if executor is Executor.SLURM:  # an orphaned run is this host's process: a job cannot wait for it
        tasks = [t for t in tasks if t.commands]
    jobs = options.jobs
    if executor is Executor.LOCAL:
        jobs = jobs or default_jobs(tasks)
        check_jobs(jobs, tasks)
    started = {t.member_id for t in tasks}
    done = sum(s.state is State.FINISHED and s.member.id not in started for s in current)
    console.print(f"study {spec.name}: {len(members)} members, {len(tasks)} to run ({executor}) in {path}")
    if tasks:
        with StudyProgress(console, len(members), done, started) as progress:
            try:
                if executor is Executor.LOCAL:

                    def copy_if_made(state: MemberState) -> bool:
                        running = running_source(state, reuse)
                        if running is not None:
                            console.print(f"{state.member.id}: waiting for the same run in {running.case}")
                        while running is not None and not local.stopping.wait(REUSE_POLL):
                            running = running_source(state, reuse)
                        source = find_sources([state], reuse).get(state.member.id)
                        if source is not None:
                            copy_in(path, state.member.id, source)
                            console.print(f"{state.member.id}: copied the run {source.case}, finished meanwhile")
                        return source is not None

                    def settle(task: Task) -> Task | None:
                        now = member_now(study, task.member_id)
                        if now.state is State.ORPHANED:
                            console.print(f"{task.member_id}: waiting for its run, which outlived its study process")
                        while now.state is State.ORPHANED and not local.stopping.wait(REUSE_POLL):
                            now = member_now(study, task.member_id)
                        if now.state in (State.ORPHANED, *_ACTIVE) or (reuse and copy_if_made(now)):
                            return None
                        commands = task.commands or member_commands(path, now, study.engine, force)
                        return Task(task.member_id, commands, task.ranks) if commands else None

                    local = LocalExecutor(path, jobs or 1, settle)
                    local.run(tasks, lambda _: progress.update(study, states(study)))
                else:
                    job_ids = slurm.submit(path, spec.name, tasks, options.slurm)
                    console.print(f"submitted Slurm job(s) {', '.join(job_ids)}")
                    while options.wait:
                        now = states(study)
                        progress.update(study, now)
                        if not any(s.state in _ACTIVE for s in now):
                            break
                        time.sleep(SLURM_POLL)
            except KeyboardInterrupt:
                if executor is Executor.SLURM:
                    console.print(f"stopped waiting; the jobs go on: `collapse study status {path}`")
                else:
                    console.print(f"interrupted; resume with `collapse study run {spec_hint(path)}`")
                raise
    final = states(study)
    write_table(path, study_table(path, final, study.reference))
    return final


def spec_hint(path: Path) -> str:
    """The arguments of `collapse study run` that continue the study in `path`."""
    return f"{path / SPEC} --out {path}"


def _fresh(member: Member) -> MemberState:
    return MemberState(member, State.INVALID if member.scene is None else State.PENDING, member.error or "")


def failures(final: list[MemberState]) -> list[str]:
    """One line per member that did not finish and is not queued or running: its state and why (with its log)."""
    return [f"{s.member.id}: {s.state.value}: {s.note}" for s in final if s.state not in (State.FINISHED, *_ACTIVE)]
