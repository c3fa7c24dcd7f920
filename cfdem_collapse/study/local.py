"""The local executor: at most N members at once on this machine (concurrent.futures thread pool).

Each worker thread runs one member's `collapse` commands one after another, as
child processes in their own session (a terminal's Ctrl-C reaches the study
only). On Ctrl-C the study stops starting members and forwards SIGINT to the
running ones: `collapse run` then stops its solver, records the run as
interrupted and keeps its outputs, and the next `study run` resumes it.
"""

from __future__ import annotations

import os
import platform
import signal
import subprocess
import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor, wait
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from cfdem_collapse.errors import StudyError
from cfdem_collapse.study.folder import log_path, release_claim, write_claim

__all__ = ["LocalExecutor", "POLL", "STOP_GRACE", "Task", "check_jobs", "default_jobs", "usable_cores"]

#: Seconds between two refreshes of the progress display.
POLL = 0.5
#: Seconds a member gets to stop cleanly after SIGINT before it is killed.
STOP_GRACE = 60.0


@dataclass(frozen=True)
class Task:
    """One member's commands and the MPI ranks it occupies."""

    member_id: str
    commands: list[list[str]]
    ranks: int


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity: a container's or a Slurm allocation's share)."""
    return len(os.sched_getaffinity(0))


def default_jobs(tasks: list[Task], cores: int | None = None) -> int:
    """As many members at once as the cores hold: cores // (largest rank count), at least 1."""
    cores = cores or usable_cores()
    return max(1, cores // max((t.ranks for t in tasks), default=1))


def check_jobs(jobs: int, tasks: list[Task], cores: int | None = None) -> None:
    """Refuse N members x ranks > cores (oversubscribed MPI ranks slow every member down)."""
    cores = cores or usable_cores()
    ranks = max((t.ranks for t in tasks), default=1)
    if jobs < 1 or jobs * ranks > cores:
        raise StudyError(f"--jobs {jobs}: must be >= 1 and jobs x {ranks} MPI ranks per member <= {cores} cores")


class LocalExecutor:
    """Runs tasks on a thread pool; `stop()` (on Ctrl-C) interrupts the running members cleanly."""

    def __init__(self, study: Path, jobs: int, settle: Callable[[Task], Task | None] | None = None) -> None:
        """``settle(task)``, called as a member's turn comes: the task to run then (its commands as the member
        stands now), or None when nothing is left to run (the member was made otherwise: a copy)."""
        self.study, self.jobs = study, jobs
        self.settle = settle
        self._running: dict[str, subprocess.Popen[bytes]] = {}
        self._lock = threading.Lock()
        self._stopping = threading.Event()

    @property
    def stopping(self) -> threading.Event:
        """Set once `stop()` is called: a ``settle`` that waits should stop waiting."""
        return self._stopping

    def _run_task(self, task: Task) -> int:
        """Run a member's commands; returns the first non-zero exit status (0 when all succeed).

        The member is claimed by this (the study's) process for the whole task, gaps between commands included.
        """
        if self.settle is not None and not self._stopping.is_set():
            settled = self.settle(task)
            if settled is None:
                return 0
            task = settled
        write_claim(self.study, task.member_id, executor="local", host=platform.node(), pid=os.getpid())
        try:
            return self._run_commands(task)
        finally:
            release_claim(self.study, task.member_id)

    def _run_commands(self, task: Task) -> int:
        with open(log_path(self.study, task.member_id), "ab") as log:
            for argv in task.commands:
                log.write(f"\n== {datetime.now(UTC).isoformat()} {' '.join(argv)}\n".encode())
                log.flush()
                with self._lock:
                    if self._stopping.is_set():
                        return -signal.SIGINT
                    process = subprocess.Popen(
                        argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True
                    )
                    self._running[task.member_id] = process
                status = process.wait()
                with self._lock:
                    self._running.pop(task.member_id, None)
                if status != 0:
                    return status
        return 0

    def run(self, tasks: list[Task], refresh: Callable[[dict[str, int]], None]) -> dict[str, int]:
        """Run all tasks, calling refresh(exit statuses so far) every POLL seconds; returns the statuses.

        KeyboardInterrupt stops the members (stop()) and is re-raised once they have exited.
        """
        statuses: dict[str, int] = {}
        with ThreadPoolExecutor(max_workers=self.jobs, thread_name_prefix="member") as pool:
            futures: dict[Future[int], str] = {pool.submit(self._run_task, t): t.member_id for t in tasks}
            try:
                pending = set(futures)
                while pending:
                    done, pending = wait(pending, timeout=POLL)
                    statuses.update({futures[f]: f.result() for f in done})
                    refresh(statuses)
            except KeyboardInterrupt:
                self.stop()
                pool.shutdown(wait=True, cancel_futures=True)
                raise
        return statuses

    def stop(self) -> None:
        """Start no more commands; SIGINT to the running members, SIGKILL to those still there after STOP_GRACE."""
        self._stopping.set()
        with self._lock:
            running = list(self._running.values())
        for process in running:
            os.killpg(process.pid, signal.SIGINT)
        for process in running:
            try:
                process.wait(timeout=STOP_GRACE)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
