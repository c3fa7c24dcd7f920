"""Run a rendered case with a solver engine, with progress, logs and a manifest.

Engines: `liggghts` (DEM only, Debian's LIGGGHTS) for dry scenes; `cfdem`
(CFDEMcoupling's cfdemSolverPiso, the steps of the case's Allrun) where it is
installed. `auto` picks the first that fits the scene. Every command's output
goes to logs/, every run is recorded in manifest.json (scene, versions of
the package and of the solvers it used, seed, command lines, wall times, exit
status); nothing produced earlier is deleted: a finished case is not re-run
unless forced, and then its results are moved to archive/<time>/. A case is
locked while it runs (run.lock, see cfdem_collapse.run.lock).
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from enum import StrEnum
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, Progress, TaskID, TextColumn, TimeRemainingColumn

from cfdem_collapse import __version__
from cfdem_collapse.case.cfd import cfd_plan
from cfdem_collapse.case.checkpoints import archive_folder, frames_after, prepare_resume, resume_point, set_aside
from cfdem_collapse.case.paths import CFDEM_CHECKPOINT, RESTART_DIR, RESUME_ENV, RUN_OUTPUTS, CasePaths, output_step
from cfdem_collapse.case.render import dem_plan
from cfdem_collapse.errors import MissingFileError, RunError
from cfdem_collapse.files import write_text
from cfdem_collapse.run.cfdem_build import BUILD_HINT, SOLVER, find_solver
from cfdem_collapse.run.lock import case_lock
from cfdem_collapse.run.solver_env import foam_env
from cfdem_collapse.scene.definition import Scene
from cfdem_collapse.scene.physics import select_physics

__all__ = ["Engine", "Manifest", "RunError", "choose_engine", "engine_commands", "load_case", "run_case"]


class Engine(StrEnum):
    """The solver engines of `collapse run --engine`."""

    AUTO = "auto"
    LIGGGHTS = "liggghts"
    CFDEM = "cfdem"
    BUILTIN = "builtin"


_THERMO_ROW = re.compile(r"^\s*(\d+)(\s+[-+0-9.eE]+)+\s*$")
_FOAM_TIME = re.compile(r"^Time = ([-+0-9.eE]+)(\s|$)")
#: Version lines of the solvers' banners: LIGGGHTS' first line, OpenFOAM's "Build  : OPENFOAM=1912 patch=...".
_VERSIONS = {
    "liggghts": re.compile(r"LIGGGHTS \(Version ([^)]*)\)"),
    "openfoam": re.compile(r"^Build\s*:\s*(.+?)\s*$"),
}
#: Last lines of a failed command's log shown with the error.
TAIL_LINES = 8


LineProgress = Callable[[str], float | None]


def liggghts_progress(dt: float) -> LineProgress:
    """Simulated time from a LIGGGHTS thermo row (step x dt; the release run starts at step 0)."""

    def parse(line: str) -> float | None:
        row = _THERMO_ROW.match(line)
        return int(row.group(1)) * dt if row else None

    return parse


def foam_progress(line: str) -> float | None:
    """Simulated time from an OpenFOAM solver's 'Time = t' line."""
    match = _FOAM_TIME.match(line)
    return float(match.group(1)) if match else None


@dataclass
class Command:
    """One solver invocation of a run."""

    name: str
    argv: list[str]
    cwd: Path
    end_time: float = 0.0  # simulated time at the end of the command (for progress); 0: none
    progress: LineProgress | None = None
    env: dict[str, str] = field(default_factory=dict)  # added to the environment

    def shell(self) -> str:
        """The command as one copy-pasteable shell line."""
        env = "".join(f"{k}={v} " for k, v in self.env.items())
        return f"(cd {shlex.quote(str(self.cwd))} && {env}{shlex.join(self.argv)})"


@dataclass
class Manifest:
    """The record of a case's runs (manifest.json)."""

    path: Path
    data: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def open(cls, case: Path) -> Manifest:
        path = CasePaths(case).manifest
        return cls(path, json.loads(path.read_text()) if path.exists() else {})

    def save(self) -> None:
        write_text(self.path, json.dumps(self.data, indent=2, default=str))

    @property
    def status(self) -> str | None:
        return self.data.get("status")


def _which(name: str, hint: str) -> str:
    exe = shutil.which(name)
    if exe is None:
        raise RunError(f"{name} not found on PATH: {hint}")
    return exe


def choose_engine(scene: Scene, engine: Engine | str) -> Engine:
    """Resolve `auto` and refuse an engine that cannot simulate the scene's physics."""
    try:
        engine = Engine(engine)
    except ValueError:
        raise RunError(f"engine = {engine!r}: choose one of {'|'.join(Engine)}") from None
    plan = select_physics(scene)
    if engine is Engine.AUTO:
        if not plan.fluid:
            return Engine.LIGGGHTS
        return Engine.CFDEM if find_solver() is not None else Engine.BUILTIN
    if plan.fluid and engine is Engine.LIGGGHTS:
        raise RunError(
            f"scene {scene.name} needs the fluid ({plan.reason}); engine 'liggghts' runs DEM only: "
            "use --engine cfdem (CFDEMcoupling) or --engine auto"
        )
    if not plan.fluid and engine is not Engine.LIGGGHTS:
        raise RunError(f"scene {scene.name} runs DEM only ({plan.reason}): use --engine liggghts or auto")
    return engine


def last_thermo_step(logs: list[Path]) -> int | None:
    """The last step of a LIGGGHTS thermo row in any of the logs (None: no row)."""
    steps = [int(row.group(1)) for log in logs for line in log.read_text(errors="replace").splitlines()
             if (row := _THERMO_ROW.match(line))]  # fmt: skip
    return max(steps, default=None)


def solver_horizon(case: Path) -> float | None:
    """The simulated time of the last ``Time =`` line in the case's cfdemSolverPiso logs (None: none): the
    write times before it are whole (`checkpoints`)."""
    logs = sorted(CasePaths(case).logs.glob(f"{SOLVER}*.log"))
    lines = [line for log in logs for line in log.read_text(errors="replace").splitlines()]
    return max((t for line in lines if (t := foam_progress(line)) is not None), default=None)


def latest_restart(case: Path) -> Path | None:
    """Newest complete LIGGGHTS restart file of an interrupted DEM-only run (None: none).

    LIGGGHTS writes and closes a step's restart file before that step's thermo row (LAMMPS's
    output.cpp, Output::write: "do dump/restart before thermo"), so a restart whose step a release log's
    thermo row has reached is complete. A newer one may have been cut by a kill or a full disk, and
    LIGGGHTS' read_restart does not notice a file that is short by its last atoms (measured: 100 bytes
    off a 255 kB restart read without an error): it is passed over, and kept.
    """
    case_paths = CasePaths(case)
    horizon = last_thermo_step(sorted(case_paths.logs.glob("release*.log")))
    if horizon is None:
        return None
    complete = [f for f in case_paths.restarts() if output_step(f) <= horizon]
    return complete[-1] if complete else None


def _mpi_launcher(n_procs: int) -> list[str]:
    if n_procs == 1:
        return []
    return [_which("mpirun", "apt-get install openmpi-bin"), "-np", str(n_procs)]


_LIGGGHTS_HINT = "apt-get install liggghts libliggghts3 (or `make setup`)"


def _liggghts_argv(n_procs: int, script: str) -> list[str]:
    """LIGGGHTS on `script`, line-buffered so progress streams and a fatal error reaches the log."""
    return [*_mpi_launcher(n_procs), "stdbuf", "-oL", _which("liggghts", _LIGGGHTS_HINT), "-in", script]


def _packing_pending(case: Path) -> bool:
    """Whether the case's packing run has yet to write its restart file."""
    return not CasePaths(case).packing.exists()


def _packing(case: Path, scene: Scene, n_procs: int) -> list[Command]:
    """The packing run (pour, settle, trim), unless its restart file exists; a killed one resumes its checkpoint."""
    if not _packing_pending(case):
        return []
    argv = _liggghts_argv(n_procs, "in.liggghts_init")
    if CasePaths(case).packing_checkpoint.exists():
        argv += ["-var", "resume_packing", "1"]
    end = dem_plan(scene).packing_steps * scene.dt
    return [Command("packing", argv, CasePaths(case).dem, end, liggghts_progress(scene.dt))]


def _mesh(case: Path) -> list[Command]:
    """blockMesh and checkMesh of the CFD box, unless the mesh exists."""
    cfd = CasePaths(case).cfd
    if (cfd / "constant/polyMesh/points").exists():
        return []
    return [Command("blockMesh", ["blockMesh"], cfd), Command("checkMesh", ["checkMesh"], cfd)]


def liggghts_commands(case: Path, scene: Scene, n_procs: int, resume: bool) -> list[Command]:
    """DEM-only sequence: packing (unless done), then the release run (a resume stopped in the packing goes on
    with the packing, then releases from its start)."""
    commands = _packing(case, scene, n_procs)
    dem = case / "DEM"
    run = _liggghts_argv(n_procs, "in.liggghts_run")
    if resume and not commands:
        restart = latest_restart(case)
        if restart is None:
            raise RunError(f"{case}: nothing to resume (no restart file in {RESTART_DIR}); run without --resume")
        run += ["-var", "restart_file", str(restart.relative_to(dem))]
    commands.append(Command("release", run, dem, scene.end_time, liggghts_progress(scene.dt)))
    return commands


def cfdem_commands(case: Path, scene: Scene, resume: bool, require_solver: bool = True) -> list[Command]:
    """The steps of the case's Allrun: mesh, packing, decomposition, cfdemSolverPiso, reconstruction.

    The processor count is the scene's (numerics.n_procs), from which the
    rendered decomposeParDict and LIGGGHTS `processors` grid derive. On resume
    the solver starts from the latest CFD time (controlDict: startFrom
    latestTime) and LIGGGHTS from the checkpoint written at that time.
    """
    found = find_solver()
    if require_solver:
        if found is None:
            raise RunError(f"{SOLVER} not found (no CFDEMcoupling build, nor on PATH): {BUILD_HINT}")
        found.check()
    solver = str(found.executable) if found is not None else SOLVER
    plan = cfd_plan(scene)
    n = plan.n_procs
    cfd = CasePaths(case).cfd
    commands = [*_mesh(case), *_packing(case, scene, n)]
    if n > 1 and not (cfd / "processor0").exists():
        commands.append(Command("decomposePar", ["decomposePar"], cfd))
    solve = [*_mpi_launcher(n), solver, *(["-parallel"] if n > 1 else [])]
    env = {**(found.env() if found is not None else {}), **_mpi_yield_env(n), **_resume_env(case, resume)}
    commands.append(Command(SOLVER, solve, cfd, plan.end_time, foam_progress, env))
    if n > 1:
        commands.append(Command("reconstructPar", ["reconstructPar", "-noLagrangian"], cfd))
    return commands


def _mpi_yield_env(n_procs: int) -> dict[str, str]:
    """On several ranks, a waiting rank yields its core (Open MPI busy-polls by default): on a machine shared
    with other work, a busy-polling rank that loses its core stalls every collective of the DEM's steps."""
    if n_procs == 1:
        return {}
    return {"OMPI_MCA_mpi_yield_when_idle": os.environ.get("OMPI_MCA_mpi_yield_when_idle", "1")}


def _resume_env(case: Path, resume: bool) -> dict[str, str]:
    """The environment that makes a coupled run start from its newest write time with its DEM checkpoint
    (`checkpoints`; a cfdemSolverPiso run's, one its log has passed), else {} (also where the resumed run is
    still in its packing: the coupled run then starts from it)."""
    if not resume or _packing_pending(case):
        return {}
    if resume_point(case, solver_horizon(case)) is None:
        raise RunError(
            f"{case}: nothing to resume (no CFD write time with its DEM checkpoint {CFDEM_CHECKPOINT.name}_<t>); "
            "run without --resume"
        )
    return {RESUME_ENV: "1"}


def engine_commands(
    case: Path, scene: Scene, engine: Engine, n_procs: int | None, resume: bool, dry_run: bool = False
) -> list[Command]:
    """The command sequence of a (resolved) engine for a case; dry_run does not require the solver.

    Reads the case folder (what is done already) but writes nothing; the case
    need not exist (a dry run of a preset).
    """
    if n_procs is not None and n_procs < 1:
        raise RunError(f"--np {n_procs}: must be >= 1")
    if engine is Engine.LIGGGHTS:
        return liggghts_commands(case, scene, n_procs or 1, resume)
    if engine is Engine.BUILTIN:
        return builtin_commands(case, scene, resume, n_procs)
    if n_procs not in (None, scene.numerics.n_procs):
        raise RunError(
            f"--np {n_procs}: a CFD-DEM case runs on its scene's numerics.n_procs = {scene.numerics.n_procs} "
            "(the mesh decomposition and the LIGGGHTS processor grid derive from it): render it with that count"
        )
    if engine is Engine.CFDEM:
        return cfdem_commands(case, scene, resume, require_solver=not dry_run)
    raise RunError(f"engine {engine}: no command sequence (resolve auto with choose_engine first)")


def builtin_commands(case: Path, scene: Scene, resume: bool, n_procs: int | None = None) -> list[Command]:
    """Packing, then the built-in coupler in a child process (a LIGGGHTS error ends that process only).

    ``n_procs`` (``--np``; default the scene's numerics.n_procs) MPI ranks run LIGGGHTS' domain
    decomposition, split along the periodic width (engine.z_split; the fluid is not decomposed, so
    the scene's CFD grid does not bind it): ``mpirun -np N python -m mpi4py -m cfdem_collapse.coupler``
    (mpi4py's runner aborts every rank when one raises). The packing runs on the scene's count.
    """
    from cfdem_collapse.coupler.engine import z_split  # numba and foamlib: only when this engine runs

    plan = cfd_plan(scene)
    n = n_procs or scene.numerics.n_procs
    try:
        z_split(n, plan.nz, "--np" if n_procs else "numerics.n_procs")
    except ValueError as error:
        raise RunError(str(error)) from None
    env = {**_mpi_yield_env(n), **_resume_env(case, resume)}
    module = ["-m", "cfdem_collapse.coupler"] if n == 1 else ["-m", "mpi4py", "-m", "cfdem_collapse.coupler"]
    coupled = Command(
        "coupler",
        [*_mpi_launcher(n), sys.executable, *module, str(case.resolve())],
        case,
        plan.end_time,
        foam_progress,
        env,
    )
    return [*_mesh(case), *_packing(case, scene, scene.numerics.n_procs), coupled]


def _cfd_time_dirs(case: Path) -> list[Path]:
    """CFD output: time directories other than 0/, and processor*/ decompositions."""
    cfd = CasePaths(case).cfd
    if not cfd.is_dir():
        return []
    out = []
    for path in cfd.iterdir():
        try:
            is_time = float(path.name) > 0
        except ValueError:
            is_time = False
        if path.is_dir() and (is_time or path.name.startswith("processor") or path.name == "postProcessing"):
            out.append(path)
    return out


def archive_outputs(case: Path) -> Path:
    """Move a previous run's outputs to archive/<UTC time>/ (never delete them); returns that folder."""
    target = archive_folder(case)
    set_aside(case, [src for src in [case / rel for rel in RUN_OUTPUTS] + _cfd_time_dirs(case) if src.exists()], target)
    return target


ProgressHook = Callable[[float, float], None]


def _wait(process: subprocess.Popen[str]) -> tuple[int, float]:
    """Exit status, and CPU seconds (user + system) of the process and every descendant it waited for.

    wait4(2) reports the rusage of the child and of its own reaped children: mpirun's ranks count.
    """
    _, status, usage = os.wait4(process.pid, 0)
    process.returncode = os.waitstatus_to_exitcode(status)
    return process.returncode, usage.ru_utime + usage.ru_stime


#: Free space kept on the case's file system beyond the next outputs (logs, manifest, the analysis's files).
MIN_FREE_BYTES = 1 << 20
#: Seconds between two looks at the free space while a command runs.
DISK_CHECK_INTERVAL = 0.5


@dataclass
class DiskGuard:
    """Stops a run before the file system under its case fills. LIGGGHTS and OpenFOAM do not check their
    writes: on a full disk they go on, leaving cut dumps, restarts and time directories behind. The next
    outputs are taken to need three times the largest file of the run so far (a dump and a restart, or a
    CFD time, each no larger than the last: the grains and cells do not grow) plus MIN_FREE_BYTES."""

    case: Path
    largest: int = 0
    _next_check: float = 0.0

    def _outputs(self) -> Iterator[Path]:
        paths = CasePaths(self.case)
        for folder in (paths.dumps, paths.restart_dir, paths.packing.parent):
            if folder.is_dir():
                yield from (p for p in folder.iterdir() if p.is_file())
        times = [d for d in _cfd_time_dirs(self.case) if d.name[0].isdigit()]
        if times:  # a CFD write: the newest time directory (decomposed cases write in processor*/ instead)
            yield from (p for p in max(times, key=lambda d: float(d.name)).rglob("*") if p.is_file())

    def shortfall(self) -> tuple[int, int] | None:
        """(free, needed) bytes when the free space is short of the next outputs' need, else None (at most
        every DISK_CHECK_INTERVAL s; None in between)."""
        now = time.monotonic()
        if now < self._next_check:
            return None
        self._next_check = now + DISK_CHECK_INTERVAL
        for path in self._outputs():
            with contextlib.suppress(FileNotFoundError):  # a file renamed or replaced meanwhile
                self.largest = max(self.largest, path.stat().st_size)
        needed = 3 * self.largest + MIN_FREE_BYTES
        free = shutil.disk_usage(self.case).free
        return (free, needed) if free < needed else None


class DiskFull(Exception):
    """A command stopped for want of disk space (DiskGuard): what it had used, and the space there was."""

    def __init__(self, cpu_time: float, free: int, needed: int) -> None:
        super().__init__()
        self.cpu_time, self.free, self.needed = cpu_time, free, needed


class CommandInterrupted(KeyboardInterrupt):
    """Ctrl-C during a command: the command was stopped; `cpu_time` is what it had used (its record keeps it)."""

    def __init__(self, cpu_time: float) -> None:
        super().__init__()
        self.cpu_time = cpu_time


def _stop(process: subprocess.Popen[str], grace: float = 20.0) -> float:
    """SIGTERM the command's process group (SIGKILL after `grace` s); its CPU seconds so far (wait4, as _wait)."""
    with contextlib.suppress(ProcessLookupError):  # the command may have ended by itself meanwhile
        os.killpg(process.pid, signal.SIGTERM)
    deadline = time.monotonic() + grace
    while (reaped := os.wait4(process.pid, os.WNOHANG))[0] == 0:
        if time.monotonic() > deadline:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(process.pid, signal.SIGKILL)
            reaped = os.wait4(process.pid, 0)
            break
        time.sleep(0.05)
    _, status, usage = reaped
    process.returncode = os.waitstatus_to_exitcode(status)
    return usage.ru_utime + usage.ru_stime


def _execute(
    command: Command, log: Path, on_progress: ProgressHook, guard: DiskGuard | None = None
) -> tuple[int, float, dict[str, str]]:
    """Run one command, teeing its output to `log`; returns (exit status, CPU seconds, solver versions).
    With `guard`, the command is stopped (DiskFull) when the disk is about to fill."""
    versions: dict[str, str] = {}
    # line-buffered: a killed run leaves every line it had read in the log (latest_restart trusts them)
    with open(log, "w", encoding="utf-8", buffering=1) as sink:
        process = subprocess.Popen(
            command.argv,
            cwd=command.cwd,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            encoding="utf-8",
            errors="replace",  # LIGGGHTS can print stray bytes when it stops on an error
            env={**foam_env(), "PWD": str(command.cwd.resolve()), **command.env},
            start_new_session=True,
        )
        try:
            assert process.stdout is not None
            for line in process.stdout:
                sink.write(line)
                for solver, pattern in _VERSIONS.items():
                    if solver not in versions and (match := pattern.search(line)):
                        versions[solver] = match.group(1)
                if command.progress and (t := command.progress(line)) is not None:
                    on_progress(t, command.end_time)
                if guard is not None and (short := guard.shortfall()) is not None:
                    raise DiskFull(_stop(process), *short)
            return (*_wait(process), versions)
        except KeyboardInterrupt:
            raise CommandInterrupted(_stop(process)) from None


def _check_state(case: Path, manifest: Manifest, resume: bool, force: bool) -> None:
    if manifest.status == "finished" and not force:
        raise RunError(f"{case} has a finished run; use --force to run again (results move to archive/)")
    if manifest.status in ("running", "interrupted", "failed") and not (resume or force):
        raise RunError(f"{case} has a {manifest.status} run; use --resume to continue it or --force to start over")


def load_case(case: Path) -> Scene:
    """The scene of a rendered case folder."""
    scene_file = CasePaths(case).scene
    if not scene_file.exists():
        raise MissingFileError(
            f"{case} is not a case folder (no scene.toml): render it with `collapse render`", path=scene_file
        )
    return Scene.load(scene_file)


def _mpirun_version(commands: list[Command]) -> dict[str, str]:
    """Open MPI's version ("mpirun (Open MPI) 4.1.4") where a command is launched by mpirun."""
    for command in commands:
        if Path(command.argv[0]).name == "mpirun":
            result = subprocess.run(
                [command.argv[0], "--version"], capture_output=True, text=True, env=foam_env(), check=False
            )
            first = result.stdout.strip().splitlines()
            return {"mpirun": first[0]} if first else {}
    return {}


def _tail(log: Path, n: int = TAIL_LINES) -> str:
    return "".join(log.read_text(errors="replace").splitlines(keepends=True)[-n:])


def run_case(
    case: Path,
    engine: Engine | str = Engine.AUTO,
    n_procs: int | None = None,
    resume: bool = False,
    force: bool = False,
    console: Console | None = None,
) -> Manifest:
    """Run a rendered case folder to its end time under the case's lock; returns the manifest.

    Everything that can be refused (engine, processes, resume, state, lock) is
    checked before anything in the case is written.
    """
    console = console or Console(stderr=True)
    scene = load_case(case)
    engine = choose_engine(scene, engine)
    if resume and force:
        raise RunError("--resume and --force exclude each other")
    with case_lock(case, notify=console.print):
        manifest = Manifest.open(case)
        _check_state(case, manifest, resume, force)
        commands = engine_commands(case, scene, engine, n_procs, resume)
        if force and manifest.status:
            console.print(f"previous results moved to {archive_outputs(case)}")
            manifest = Manifest.open(case)
        if resume:
            _set_aside_for_resume(case, scene, engine, console)
        return _run_commands(case, scene, engine, n_procs, commands, manifest, console)


def _set_aside_for_resume(case: Path, scene: Scene, engine: Engine, console: Console) -> None:
    """Move what a resumed run writes again to archive/ (`checkpoints.set_aside`): the frames after the DEM-only
    run's restart; cfdemSolverPiso's later time folders, checkpoints and frames (the built-in coupler does this
    itself, on rank 0)."""
    if engine is Engine.LIGGGHTS:
        restart = latest_restart(case)
        if restart is not None:
            moved = set_aside(case, frames_after(case, output_step(restart)))
            console.print(f"resuming at step {output_step(restart)} ({restart.name}); set aside: {len(moved)}")
    elif engine is Engine.CFDEM:
        prepared = prepare_resume(case, scene.dt, solver_horizon(case))
        if prepared is not None:
            point, moved = prepared
            console.print(f"resuming at t = {point.time:g} s ({point.checkpoint.name}); set aside: {len(moved)}")


def _run_commands(
    case: Path,
    scene: Scene,
    engine: Engine,
    n_procs: int | None,
    commands: list[Command],
    manifest: Manifest,
    console: Console,
) -> Manifest:
    """Execute the commands in order, recording each in the manifest."""
    case_paths = CasePaths(case)
    for folder in (case_paths.logs, case_paths.dumps, case_paths.restart_dir):
        folder.mkdir(parents=True, exist_ok=True)
    versions = {"cfdem_collapse": __version__, "python": sys.version.split()[0], "host": platform.node()}
    manifest.data.update(
        {
            "scene": scene.to_dict(),
            "engine": engine.value,
            "n_procs": n_procs or scene.numerics.n_procs,
            "seed": scene.numerics.seed,
            "dt": scene.dt,
            "end_time": scene.end_time,
            "n_steps": scene.n_steps,
            "versions": {**manifest.data.get("versions", {}), **versions, **_mpirun_version(commands)},
            "status": "running",
        }
    )
    manifest.data.setdefault("commands", [])
    manifest.save()
    for command in commands:
        attempt = sum(c["name"] == command.name for c in manifest.data["commands"])
        log = case_paths.log(command.name, attempt)
        record: dict[str, Any] = {
            "name": command.name,
            "argv": command.argv,
            "cwd": str(command.cwd),
            "env": command.env,
            "log": str(log),
            "started": datetime.now(UTC).isoformat(),
        }
        manifest.data["commands"].append(record)
        manifest.save()  # before the command starts: a run killed outright still counts it (its log is not reused)
        start = time.perf_counter()
        try:
            with _progress_bar(console, command.name) as hook:
                status, cpu_time, solver_versions = _execute(command, log, hook, DiskGuard(case))
        except DiskFull as full:
            record.update(wall_time=time.perf_counter() - start, cpu_time=full.cpu_time, exit_status="disk full")
            manifest.data["status"] = "interrupted"
            with contextlib.suppress(OSError):  # no room even for the manifest: the old one stays, whole
                manifest.save()
            raise RunError(
                f"stopped {command.name}: {case.resolve()} has {full.free / 1e6:.1f} MB free, less than the "
                f"{full.needed / 1e6:.1f} MB its next outputs need; outputs kept: free space, then "
                f"`collapse run {case} --resume`",
                path=case,
                log=log,
            ) from None
        except KeyboardInterrupt as interrupt:  # in the command, or while it was being started (no CPU of it then)
            cpu_time = interrupt.cpu_time if isinstance(interrupt, CommandInterrupted) else 0.0
            record.update(wall_time=time.perf_counter() - start, cpu_time=cpu_time, exit_status="interrupted")
            manifest.data["status"] = "interrupted"
            manifest.save()
            raise RunError(
                f"interrupted during {command.name}; outputs kept; continue with `collapse run {case} --resume`",
                path=case,
                log=log,
            ) from None
        record.update(wall_time=time.perf_counter() - start, cpu_time=cpu_time, exit_status=status)
        manifest.data["versions"].update(solver_versions)
        if status != 0:
            manifest.data["status"] = "failed"
            manifest.save()
            raise RunError(
                f"{command.name} failed (exit {status}); its log is {log}; outputs kept: fix the cause, then "
                f"`collapse run {case} --resume` (or --force to start over)",
                path=case,
                log=log,
                tail=_tail(log),
            )
        manifest.save()
    manifest.data["status"] = "finished"
    for total in ("wall_time", "cpu_time"):
        manifest.data[total] = sum(c.get(total, 0.0) for c in manifest.data["commands"])
    manifest.save()
    return manifest


#: The share of a command's simulated span that must have passed before its ETA is shown: a rate over less is
#: start-up (reading a restart, the first neighbour lists, numba's cache) more than the run.
ETA_MIN_PROGRESS = 0.05


def eta(first_t: float, t: float, end: float, elapsed: float) -> float | None:
    """Seconds left at the mean rate since the first progress reading (`elapsed` s ago, at simulated time
    `first_t`: a resumed run starts past 0), or None before ETA_MIN_PROGRESS of the span is done or at its end."""
    span, done = end - first_t, t - first_t
    if t >= end or span <= 0 or done < ETA_MIN_PROGRESS * span:
        return None
    return elapsed * (end - t) / done


class _progress_bar:
    """Rich progress bar over simulated time, with ETA; plain lines every 10% when not on a terminal."""

    def __init__(self, console: Console, name: str) -> None:
        self.console, self.name = console, name
        self.progress = Progress(
            TextColumn(name),
            BarColumn(),
            TextColumn("t = {task.fields[t]:.4g} / {task.total:.4g} s"),
            TimeRemainingColumn(),
            console=console,
            disable=not console.is_terminal,
        )
        self.task: TaskID | None = None
        self.first: tuple[float, float] | None = None  # (simulated time, perf_counter) of the first reading
        self.last_decile = -1

    def __enter__(self) -> ProgressHook:
        self.progress.__enter__()
        return self.update

    def update(self, t: float, end: float) -> None:
        if self.task is None:
            self.task = self.progress.add_task(self.name, total=end, t=0.0)
        self.progress.update(self.task, completed=min(t, end), t=t)
        if self.first is None:
            self.first = (t, time.perf_counter())
        decile = int(10 * t / end)
        if not self.console.is_terminal and decile > self.last_decile:
            self.last_decile = decile
            left = eta(self.first[0], t, end, time.perf_counter() - self.first[1])
            shown = f", ETA {left:.0f} s" if left is not None else ""
            self.console.print(f"{self.name}: t = {t:.4g} / {end:.4g} s ({100 * t / end:.0f}%{shown})")

    def __exit__(self, *exc: object) -> None:
        self.progress.__exit__(None, None, None)
