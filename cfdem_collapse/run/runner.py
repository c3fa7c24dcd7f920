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
import platform
import shutil
import sys
import time
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from rich.console import Console

from cfdem_collapse import __version__
from cfdem_collapse.case.checkpoints import archive_folder, frames_after, prepare_resume, set_aside
from cfdem_collapse.case.paths import LOGS, RUN_OUTPUTS, CasePaths, cfd_outputs, output_step
from cfdem_collapse.errors import MissingFileError, RunError
from cfdem_collapse.run.engines import (
    Engine,
    RunOptions,
    choose_engine,
    engine_commands,
    latest_restart,
    solver_horizon,
)
from cfdem_collapse.run.lock import case_lock
from cfdem_collapse.run.manifest import Manifest
from cfdem_collapse.run.packing_search import packing_pending, packing_record, set_aside_rejected
from cfdem_collapse.run.processes import Command, CommandInterrupted, DiskFull, DiskGuard, execute, mpirun_version, tail
from cfdem_collapse.run.progress import ProgressBar
from cfdem_collapse.scene.definition import Scene

__all__ = ["Engine", "Manifest", "RunError", "RunOptions", "archive_outputs", "load_case", "run_case"]


def archive_outputs(case: Path) -> Path:
    """Move a previous run's outputs to archive/<UTC time>/ (never delete them); returns that folder."""
    target = archive_folder(case)
    set_aside(case, [src for src in [case / rel for rel in RUN_OUTPUTS] + cfd_outputs(case) if src.exists()], target)
    return target


def _restore_logs(case: Path, records: list[dict[str, Any]], archive: Path) -> list[Path]:
    """Copy the logs of `records` back from `archive` into the case's logs/ (the archive stays whole)."""
    restored = []
    for record in records:
        name = Path(record["log"]).name
        source, target = archive / LOGS / name, CasePaths(case).logs / name
        if source.is_file() and not target.exists():
            shutil.copy2(source, target)
            restored.append(target)
    return restored


def _kept_records(case: Path, scene: Scene, before: dict[str, Any], archive: Path) -> dict[str, Any]:
    """What a forced run takes from the run before, whose outputs went to `archive`: --force keeps the mesh and a
    finished packing and the run reuses them (`paths.RUN_OUTPUTS`), so their commands' records and logs and the
    packing's record stay the case's: the run still says how its column was packed (grains, phi) and what all of
    it cost. A search's packing that was not accepted is not kept (the search starts again)."""
    commands = before.get("commands", [])
    kept_mesh = (CasePaths(case).cfd / "constant/polyMesh/points").exists()
    mesh = [c for c in commands if c.get("name") in ("blockMesh", "checkMesh")] if kept_mesh else []
    _restore_logs(case, mesh, archive)
    packing = [c for c in commands if c.get("name") == "packing"]
    restored = _restore_logs(case, packing, archive)
    if packing_pending(case, scene):
        for log in restored:
            log.unlink()
        return {"commands": mesh}
    return {"commands": mesh + packing, "packing": before.get("packing", {})}


def _check_state(case: Path, manifest: Manifest, options: RunOptions) -> None:
    if manifest.status == "finished" and not options.force:
        raise RunError(f"{case} has a finished run; use --force to run again (results move to archive/)")
    if manifest.status in ("running", "interrupted", "failed") and not (options.resume or options.force):
        raise RunError(f"{case} has a {manifest.status} run; use --resume to continue it or --force to start over")


def load_case(case: Path) -> Scene:
    """The scene of a rendered case folder."""
    scene_file = CasePaths(case).scene
    if not scene_file.exists():
        raise MissingFileError(
            f"{case} is not a case folder (no scene.toml): render it with `collapse render`", path=scene_file
        )
    return Scene.load(scene_file)


def run_case(case: Path, options: RunOptions | None = None, *, console: Console | None = None) -> Manifest:
    """Run a rendered case folder to its end time under the case's lock; returns the manifest.

    Everything that can be refused (engine, processes, resume, state, lock) is
    checked before anything in the case is written.
    """
    console = console or Console(stderr=True)
    options = options or RunOptions()
    scene = load_case(case)
    options = replace(options, engine=choose_engine(scene, options.engine))
    if options.resume and options.force:
        raise RunError("--resume and --force exclude each other")
    with case_lock(case, notify=console.print):
        manifest = Manifest.open(case)
        _check_state(case, manifest, options)
        commands = engine_commands(case, scene, options)
        if options.force and manifest.status:
            before, archive = manifest.data, archive_outputs(case)
            console.print(f"previous results moved to {archive}")
            CasePaths(case).logs.mkdir(exist_ok=True)
            manifest = Manifest.open(case)
            manifest.data.update(_kept_records(case, scene, before, archive))
            commands = engine_commands(case, scene, options)  # the packing of a search starts again
        if options.resume:
            _set_aside_for_resume(case, scene, options.engine, console)
        set_aside_rejected(case, scene)
        return _run_commands(case, scene, commands, manifest, options=options, console=console)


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
    case: Path, scene: Scene, commands: list[Command], manifest: Manifest, *, options: RunOptions, console: Console
) -> Manifest:
    """Execute the commands in order, recording each in the manifest."""
    case_paths = CasePaths(case)
    for folder in (case_paths.logs, case_paths.dumps, case_paths.restart_dir):
        folder.mkdir(parents=True, exist_ok=True)
    versions = {"cfdem_collapse": __version__, "python": sys.version.split()[0], "host": platform.node()}
    manifest.data.update(
        {
            "scene": scene.to_dict(),
            "engine": options.engine.value,
            "n_procs": options.n_procs or scene.numerics.n_procs,
            "seed": scene.numerics.seed,
            "dt": scene.dt,
            "end_time": scene.end_time,
            "n_steps": scene.n_steps,
            "versions": {**manifest.data.get("versions", {}), **versions, **mpirun_version(commands)},
            "status": "running",
        }
    )
    manifest.data.setdefault("commands", [])
    try:
        manifest.save()
        _run_queue(case, scene, list(commands), manifest, console=console)
    except KeyboardInterrupt:  # between two commands: after the manifest said running, before a command's record
        manifest.data["status"] = "interrupted"
        manifest.save()
        raise RunError(
            f"interrupted between commands; outputs kept; continue with `collapse run {case} --resume`", path=case
        ) from None
    manifest.data["status"] = "finished"
    for total in ("wall_time", "cpu_time"):
        manifest.data[total] = sum(c.get(total, 0.0) for c in manifest.data["commands"])
    manifest.save()
    return manifest


def _run_queue(case: Path, scene: Scene, queue: list[Command], manifest: Manifest, *, console: Console) -> None:
    """Run the commands of `queue` in order (a command's `then` may put the next one first), each recorded in
    the manifest; an interrupt in a command marks the run interrupted (`_run_commands` catches those between)."""
    case_paths = CasePaths(case)
    while queue:
        command = queue.pop(0)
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
            with ProgressBar(console, command.name) as hook:
                status, cpu_time, solver_versions = execute(command, log, hook, DiskGuard(case))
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
                tail=tail(log),
            )
        if command.name == "packing":
            manifest.data["packing"] = packing_record(case, scene)
        try:
            follow = command.then(console.print) if command.then else None
        except RunError:
            manifest.data["status"] = "failed"
            raise
        finally:
            manifest.save()
        if follow is not None:
            queue.insert(0, follow)
