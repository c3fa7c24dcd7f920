"""Progress of a solver command: simulated time read from its log lines, a progress bar, the ETA.

LIGGGHTS' thermo rows give the step (x dt: the simulated time), OpenFOAM solvers their ``Time =`` lines. On a
terminal the bar is rich's; elsewhere (a log, a study member) a plain line every 10% of the command's span.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, Progress, TaskID, TextColumn, TimeRemainingColumn

__all__ = [
    "ETA_MIN_PROGRESS", "LineProgress", "ProgressBar", "ProgressHook", "eta", "foam_progress", "last_thermo_step",
    "liggghts_progress",
]  # fmt: skip


#: A LIGGGHTS thermo row: the step, then numbers.
THERMO_ROW = re.compile(r"^\s*(\d+)(\s+[-+0-9.eE]+)+\s*$")
#: An OpenFOAM solver's time line.
_FOAM_TIME = re.compile(r"^Time = ([-+0-9.eE]+)(\s|$)")
#: Simulated time from one log line, or None.
LineProgress = Callable[[str], float | None]
#: Told (simulated time, end time) at every progress reading.
ProgressHook = Callable[[float, float], None]


def liggghts_progress(dt: float) -> LineProgress:
    """Simulated time from a LIGGGHTS thermo row (step x dt; the release run starts at step 0)."""

    def parse(line: str) -> float | None:
        row = THERMO_ROW.match(line)
        return int(row.group(1)) * dt if row else None

    return parse


def foam_progress(line: str) -> float | None:
    """Simulated time from an OpenFOAM solver's 'Time = t' line."""
    match = _FOAM_TIME.match(line)
    return float(match.group(1)) if match else None


def last_thermo_step(logs: list[Path]) -> int | None:
    """The last step of a LIGGGHTS thermo row in any of the logs (None: no row)."""
    steps = [int(row.group(1)) for log in logs for line in log.read_text(errors="replace").splitlines()
             if (row := THERMO_ROW.match(line))]  # fmt: skip
    return max(steps, default=None)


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


class ProgressBar:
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
