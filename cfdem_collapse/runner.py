"""Run a rendered case with a solver engine, with progress, logs and a manifest.

Engines: `liggghts` (DEM only, Debian's LIGGGHTS) for dry scenes; `cfdem`
(CFDEMcoupling's cfdemSolverPiso) where it is installed. `auto` picks the
first that fits the scene. Every command's output goes to logs/, every run
is recorded in manifest.json (scene, versions, seed, command lines, wall
times, exit status); nothing produced earlier is deleted: a finished case is
not re-run unless forced, and then its results are moved to archive/<time>/.
"""

from __future__ import annotations

import json
import os
import platform
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, Progress, TaskID, TextColumn, TimeRemainingColumn

from cfdem_collapse import __version__
from cfdem_collapse.physics import select_physics
from cfdem_collapse.render import dem_context
from cfdem_collapse.scene import Scene
from cfdem_collapse.solvers import mpi_env

ENGINES = ("auto", "liggghts", "cfdem", "builtin")
MANIFEST = "manifest.json"
PACKING = Path("DEM/post/packing.restart")
RESTART_DIR = Path("DEM/post/restart")
#: What a run produces (moved to archive/ by --force; the packing is kept).
RUN_OUTPUTS = ("DEM/post/dumps", "DEM/post/restart", "logs", "post", "figures", MANIFEST)

_THERMO_ROW = re.compile(r"^\s*(\d+)(\s+[-+0-9.eE]+)+\s*$")
_VERSION = re.compile(r"LIGGGHTS \(Version ([^)]*)\)")


class RunError(RuntimeError):
    """A run that cannot start or did not finish; the message says why and what to do."""


@dataclass
class Command:
    """One solver invocation of a run."""

    name: str
    argv: list[str]
    cwd: Path
    n_steps: int  # DEM steps this command integrates (for progress)
    dt: float


@dataclass
class Manifest:
    """The record of a case's runs (manifest.json)."""

    path: Path
    data: dict = field(default_factory=dict)

    @classmethod
    def open(cls, case: Path) -> Manifest:
        path = case / MANIFEST
        return cls(path, json.loads(path.read_text()) if path.exists() else {})

    def save(self) -> None:
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.data, indent=2, default=str))
        tmp.replace(self.path)

    @property
    def status(self) -> str | None:
        return self.data.get("status")


def choose_engine(scene: Scene, engine: str) -> str:
    """Resolve `auto` and refuse an engine that cannot simulate the scene's physics."""
    if engine not in ENGINES:
        raise RunError(f"engine = {engine!r}: choose one of {'|'.join(ENGINES)}")
    plan = select_physics(scene)
    if engine == "auto":
        if not plan.fluid:
            return "liggghts"
        if shutil.which("cfdemSolverPiso"):
            return "cfdem"
        engine = "builtin"
    if engine == "liggghts" and plan.fluid:
        raise RunError(
            f"scene {scene.name} needs the fluid ({plan.reason}); engine 'liggghts' runs DEM only: "
            "use --engine cfdem (CFDEMcoupling) or --engine auto"
        )
    if engine == "cfdem" and not shutil.which("cfdemSolverPiso"):
        raise RunError(
            "engine 'cfdem' needs CFDEMcoupling's cfdemSolverPiso on PATH (CFDEMcoupling-PUBLIC 3.8 built "
            "against OpenFOAM-6; source its bashrc). It is not packaged by Debian."
        )
    if engine == "builtin":
        raise RunError(
            f"scene {scene.name} needs CFD-DEM ({plan.reason}), but CFDEMcoupling (cfdemSolverPiso) is not "
            "on PATH and this version has no built-in coupler yet: install CFDEMcoupling or run a dry scene"
        )
    if engine == "cfdem":
        raise RunError("engine 'cfdem' is rendered (Allrun) but not yet driven by `collapse run`: run ./Allrun")
    return engine


def latest_restart(case: Path) -> Path | None:
    """Newest LIGGGHTS restart file of an interrupted run."""
    files = sorted((case / RESTART_DIR).glob("run.*.restart"), key=lambda p: int(p.name.split(".")[1]))
    return files[-1] if files else None


def liggghts_commands(case: Path, scene: Scene, n_procs: int, resume: bool) -> list[Command]:
    """The DEM-only command sequence: packing (unless done), then the release run."""
    exe = shutil.which("liggghts")
    if exe is None:
        raise RunError("LIGGGHTS not found on PATH: apt-get install liggghts libliggghts3 (or `make setup`)")
    launcher: list[str] = []
    if n_procs > 1:
        mpirun = shutil.which("mpirun")
        if mpirun is None:
            raise RunError(f"--np {n_procs} needs mpirun: apt-get install openmpi-bin")
        launcher = [mpirun, "-np", str(n_procs)]
    # Line-buffered, so progress streams and a fatal LIGGGHTS error reaches the log.
    exe_line = [*launcher, "stdbuf", "-oL", exe]
    dem = case / "DEM"
    commands = []
    if not (case / PACKING).exists():
        n_settle = dem_context(scene)["n_settle_steps"]
        commands.append(Command("packing", [*exe_line, "-in", "in.liggghts_init"], dem, n_settle, scene.dt))
    run = [*exe_line, "-in", "in.liggghts_run"]
    if resume:
        restart = latest_restart(case)
        if restart is None:
            raise RunError(f"{case}: nothing to resume (no restart file in {RESTART_DIR}); run without --resume")
        run += ["-var", "restart_file", str(restart.relative_to(dem))]
    commands.append(Command("release", run, dem, scene.n_steps, scene.dt))
    return commands


def archive_outputs(case: Path) -> Path:
    """Move a previous run's outputs to archive/<UTC time>/ (never delete them)."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    target = case / "archive" / stamp
    for rel in RUN_OUTPUTS:
        src = case / rel
        if src.exists():
            (target / rel).parent.mkdir(parents=True, exist_ok=True)
            src.rename(target / rel)
    return target


ProgressHook = Callable[[float, float], None]


def _execute(command: Command, log: Path, on_progress: ProgressHook | None) -> tuple[int, str]:
    """Run one command, teeing its output to `log`; returns (exit status, solver version)."""
    version = ""
    with open(log, "w") as sink:
        process = subprocess.Popen(
            command.argv,
            cwd=command.cwd,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            text=True,
            env=mpi_env(),
            start_new_session=True,
        )
        try:
            assert process.stdout is not None
            for line in process.stdout:
                sink.write(line)
                if not version and (match := _VERSION.search(line)):
                    version = match.group(1)
                if on_progress and (row := _THERMO_ROW.match(line)):
                    on_progress(int(row.group(1)) * command.dt, command.n_steps * command.dt)
            return process.wait(), version
        except KeyboardInterrupt:
            os.killpg(process.pid, signal.SIGTERM)
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
            raise


def run_case(
    case: Path,
    engine: str = "auto",
    n_procs: int = 1,
    resume: bool = False,
    force: bool = False,
    console: Console | None = None,
) -> Manifest:
    """Run a rendered case folder to its end time; returns the manifest."""
    console = console or Console(stderr=True)
    scene_file = case / "scene.toml"
    if not scene_file.exists():
        raise RunError(f"{case} is not a case folder (no scene.toml): render it with `collapse render`")
    scene = Scene.load(scene_file)
    engine = choose_engine(scene, engine)
    manifest = Manifest.open(case)
    if manifest.status == "finished" and not force:
        raise RunError(f"{case} has a finished run; use --force to run again (results move to archive/)")
    if resume and force:
        raise RunError("--resume and --force exclude each other")
    if manifest.status in ("running", "interrupted", "failed") and not (resume or force):
        raise RunError(f"{case} has a {manifest.status} run; use --resume to continue it or --force to start over")
    if force and manifest.status:
        moved = archive_outputs(case)
        console.print(f"previous results moved to {moved}")
        manifest = Manifest.open(case)
    commands = liggghts_commands(case, scene, n_procs, resume)
    (case / "logs").mkdir(exist_ok=True)
    (case / "DEM/post/dumps").mkdir(parents=True, exist_ok=True)
    (case / RESTART_DIR).mkdir(parents=True, exist_ok=True)
    manifest.data.update(
        {
            "scene": scene.to_dict(),
            "engine": engine,
            "n_procs": n_procs,
            "seed": scene.numerics.seed,
            "dt": scene.dt,
            "end_time": scene.end_time,
            "n_steps": scene.n_steps,
            "versions": {"cfdem_collapse": __version__, "python": sys.version.split()[0], "host": platform.node()},
            "status": "running",
        }
    )
    manifest.data.setdefault("commands", [])
    manifest.save()
    for command in commands:
        log = case / "logs" / f"{command.name}{'_resumed' if resume and command.name == 'release' else ''}.log"
        record = {"name": command.name, "argv": command.argv, "cwd": str(command.cwd), "log": str(log)}
        record["started"] = datetime.now(timezone.utc).isoformat()
        manifest.data["commands"].append(record)
        start = time.perf_counter()
        try:
            with _progress_bar(console, command.name) as hook:
                status, version = _execute(command, log, hook)
        except KeyboardInterrupt:
            record.update(wall_time=time.perf_counter() - start, exit_status="interrupted")
            manifest.data["status"] = "interrupted"
            manifest.save()
            raise RunError(f"interrupted during {command.name}; outputs kept; continue with `collapse run {case} --resume`")
        record.update(wall_time=time.perf_counter() - start, exit_status=status)
        if version:
            manifest.data["versions"]["liggghts"] = version
        if status != 0:
            manifest.data["status"] = "failed"
            manifest.save()
            tail = "".join(log.read_text().splitlines(keepends=True)[-8:])
            raise RunError(f"{command.name} failed (exit {status}); see {log}:\n{tail}")
        manifest.save()
    manifest.data["status"] = "finished"
    manifest.data["wall_time"] = sum(c.get("wall_time", 0.0) for c in manifest.data["commands"])
    manifest.save()
    return manifest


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
        self.start = time.perf_counter()
        self.last_decile = -1

    def __enter__(self) -> ProgressHook:
        self.progress.__enter__()
        return self.update

    def update(self, t: float, end: float) -> None:
        if self.task is None:
            self.task = self.progress.add_task(self.name, total=end, t=0.0)
        self.progress.update(self.task, completed=min(t, end), t=t)
        decile = int(10 * t / end)
        if not self.console.is_terminal and decile > self.last_decile:
            self.last_decile = decile
            elapsed = time.perf_counter() - self.start
            eta = f", ETA {elapsed * (end - t) / t:.0f} s" if t > 0 else ""
            self.console.print(f"{self.name}: t = {t:.4g} / {end:.4g} s ({100 * t / end:.0f}%{eta})")

    def __exit__(self, *exc: object) -> None:
        self.progress.__exit__(None, None, None)
