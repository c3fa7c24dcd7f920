"""One solver command as a process: its log, CPU time (of every MPI rank), solver versions, disk and Ctrl-C.

A command runs in a session of its own (so that a stop reaches mpirun's ranks), its output teed line by line
to its log; wait4(2) gives the CPU time of the process and of every descendant it reaped. A DiskGuard stops it
before the case's file system fills; Ctrl-C stops its process group and reports the CPU time used.
"""

from __future__ import annotations

import contextlib
import os
import re
import shlex
import shutil
import signal
import subprocess
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from cfdem_collapse.case.paths import CasePaths, cfd_outputs
from cfdem_collapse.run.progress import LineProgress, ProgressHook
from cfdem_collapse.run.solver_env import foam_env

__all__ = [
    "TAIL_LINES", "Command", "CommandInterrupted", "DiskFull", "DiskGuard", "execute", "mpirun_version", "tail",
]  # fmt: skip


#: Version lines of the solvers' banners: LIGGGHTS' first line, OpenFOAM's "Build  : OPENFOAM=1912 patch=...".
_VERSIONS = {
    "liggghts": re.compile(r"LIGGGHTS \(Version ([^)]*)\)"),
    "openfoam": re.compile(r"^Build\s*:\s*(.+?)\s*$"),
}

#: Last lines of a failed command's log shown with the error.
TAIL_LINES = 8


@dataclass
class Command:
    """One solver invocation of a run."""

    name: str
    argv: list[str]
    cwd: Path
    end_time: float = 0.0  # simulated time at the end of the command (for progress); 0: none
    progress: LineProgress | None = None
    env: dict[str, str] = field(default_factory=dict)  # added to the environment
    #: what runs next, decided once this command has succeeded (None: nothing): given a function that prints
    #: to the run's console, returns the next command or None
    then: Callable[[Callable[[str], object]], Command | None] | None = None

    def shell(self) -> str:
        """The command as one copy-pasteable shell line."""
        env = "".join(f"{k}={v} " for k, v in self.env.items())
        return f"(cd {shlex.quote(str(self.cwd))} && {env}{shlex.join(self.argv)})"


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
DISK_CHECK_INTERVAL = 0.1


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
        times = [d for d in cfd_outputs(self.case) if d.name[0].isdigit()]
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


def execute(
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


def mpirun_version(commands: list[Command]) -> dict[str, str]:
    """Open MPI's version ("mpirun (Open MPI) 4.1.4") where a command is launched by mpirun."""
    for command in commands:
        if Path(command.argv[0]).name == "mpirun":
            result = subprocess.run(
                [command.argv[0], "--version"], capture_output=True, text=True, env=foam_env(), check=False
            )
            first = result.stdout.strip().splitlines()
            return {"mpirun": first[0]} if first else {}
    return {}


def tail(log: Path, n: int = TAIL_LINES) -> str:
    """The last `n` lines of a log (shown with a failed command's error)."""
    return "".join(log.read_text(errors="replace").splitlines(keepends=True)[-n:])
