"""The built-in coupler's progress lines (`engine.ProgressLines`): every coupling step in a short run; in a long one
at most `engine.PROGRESS_LINES` lines plus one per write time, each with the worst continuity residual (and its
step's d(alpha)/dt) and the largest CFL number of the steps since the line before, so that decimating the log
hides no bad step. And the closing split line (`engine.read_split`), read wherever it starts on its line."""

from __future__ import annotations

import re

import numpy as np

from cfdem_collapse.coupler.engine import PROGRESS_LINES, ProgressLines, StepTimes, read_split
from cfdem_collapse.coupler.fluid import StepReport
from cfdem_collapse.run.progress import foam_progress

LINE = re.compile(r"Time = (\S+)  continuity (\S+) of ddt\(alpha\) (\S+)  CFL (\S+)$")


def _lines(n_steps: int, write_every: int, residuals: np.ndarray, cfl: np.ndarray) -> list[str]:
    progress = ProgressLines(n_steps, write_every)
    reports = (
        StepReport(float(r), 0.0, ddt_eps_mean=10.0 * float(r), max_cfl=float(c))
        for r, c in zip(residuals, cfl, strict=True)
    )
    return [line for k, report in enumerate(reports) if (line := progress.add(k, (k + 1) * 1e-5, report)) is not None]


def test_a_short_run_prints_every_step() -> None:
    residuals = np.linspace(1e-12, 2e-12, 300)
    lines = _lines(300, 100, residuals, np.full(300, 0.01))
    assert len(lines) == 300
    times = [foam_progress(line) for line in lines]  # as the progress reader of `collapse run` reads them
    assert np.allclose(times, [(k + 1) * 1e-5 for k in range(300)], rtol=1e-9)


def test_a_long_run_prints_the_worst_step_of_each_stretch() -> None:
    n, write_every = 10 * PROGRESS_LINES + 7, 3001
    rng = np.random.default_rng(0)
    residuals, cfl = rng.random(n) * 1e-10, rng.random(n) * 0.1
    residuals[4321], cfl[9876] = 5e-6, 0.9  # one bad step each
    lines = _lines(n, write_every, residuals, cfl)
    every = n // PROGRESS_LINES
    due = sorted({k for k in range(1, n + 1) if k % every == 0 or k % write_every == 0 or k == n})
    assert len(lines) == len(due) <= PROGRESS_LINES + n // write_every + 1
    parsed = np.array([[float(x) for x in LINE.match(line).groups()] for line in lines])
    assert np.allclose(parsed[:, 0], np.array(due) * 1e-5)  # ends at the last step, at every write time
    starts = [0, *due[:-1]]
    worst = [residuals[a:b].max() for a, b in zip(starts, due, strict=True)]
    assert np.allclose(parsed[:, 1], worst, rtol=1e-2)  # the worst residual of each stretch (3 digits)
    assert np.allclose(parsed[:, 2], 10.0 * np.array(worst), rtol=1e-2)  # with its own step's d(alpha)/dt
    assert np.allclose(parsed[:, 3], [cfl[a:b].max() for a, b in zip(starts, due, strict=True)], rtol=1e-2)
    assert parsed[:, 1].max() == 5e-6 and parsed[:, 3].max() == 0.9  # no bad step hidden


def test_the_split_line_is_read_behind_what_another_rank_printed() -> None:
    """On 2 ranks rank 1's exit output (ESC[0m, unterminated) can come first on the split line's line."""
    times = StepTimes(dem=0.3, exchange=0.05, fluid=0.2, total=0.6, cpu=0.55, steps=100)
    line = f"{times.split()} ranks=2 fluid=root"
    log = f"Time = 0.001  continuity 1e-10 of ddt(alpha) 0  CFL 0.01  wall 1.0 s\n\x1b[0m{line}\n\x1b[0m\n"
    split = read_split(log)
    assert split is not None
    assert split["dem"] == 3.0 and split["fluid"] == 2.0 and split["cpu"] == 5.5 and split["ranks"] == 2
    assert split["total"] == 6.0 and "overlap" not in split and "fluid=root" in line
    assert read_split(log.replace("coupling split", "coupling")) is None
