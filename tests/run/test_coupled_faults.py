"""Crash consistency of the coupled engines on the real solvers: a coupled run killed at any moment resumes
from its newest write time that has both its fluid fields and its DEM checkpoint (`case.checkpoints`).

The run is killed with SIGKILL on its whole process group at random moments of the release, several times
over, on the built-in coupler and on cfdemSolverPiso; the one state a random kill rarely hits on the built-in
coupler (the fluid's time folder written, its DEM checkpoint not yet) is also made on purpose, from a killed
run's real output, by taking its newest checkpoint away (tests/run/test_cfdem_runs.py makes cfdemSolverPiso's).
"""

from __future__ import annotations

import json
import random
import re
import shutil
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from foamlib import FoamFile

from cfdem_collapse.case import checkpoints
from cfdem_collapse.case.cfd import cfd_plan
from cfdem_collapse.case.paths import ARCHIVE, PACKING
from cfdem_collapse.case.render import render_case
from cfdem_collapse.run.cfdem_build import find_solver
from cfdem_collapse.run.engines import solver_horizon
from cfdem_collapse.scene import presets
from cfdem_collapse.scene.definition import Scene
from tests.conftest import COLLAPSE, collapse
from tests.run.test_faults import kill

pytestmark = pytest.mark.solver

ENGINES = [
    "builtin",
    pytest.param("cfdem", marks=pytest.mark.skipif(find_solver() is None, reason="CFDEMcoupling is not built here")),
]
CFD_STEPS, WRITES = 400, 20


def coupled_scene() -> Scene:
    """A soft IM column at h_i = 6 d_p (few DEM steps per CFD step), written 20 times over 400 CFD steps."""
    scene = presets.preset("inertial", "M", 6).replace(particles={"youngs_modulus": 2.5e6})
    return scene.replace(numerics={"end_time": CFD_STEPS * cfd_plan(scene).dt, "n_frames": WRITES})


def write_times(case: Path) -> list[str]:
    """The CFD time folders of a case, in time order."""
    return sorted((f.name for f in (case / "CFD").iterdir() if f.name[0].isdigit() and f.name != "0"), key=float)


@pytest.fixture(scope="module")
def packed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    case = tmp_path_factory.mktemp("builtin") / "packed"
    render_case(coupled_scene(), case)
    packing = subprocess.run(["liggghts", "-in", "in.liggghts_init"], cwd=case / "DEM", capture_output=True, text=True)
    assert packing.returncode == 0, packing.stdout[-2000:]
    return case


def copy(packed: Path, case: Path) -> Path:
    render_case(coupled_scene(), case)
    (case / PACKING).parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(packed / PACKING, case / PACKING)
    return case


@pytest.fixture(scope="module")
def uninterrupted(packed: Path) -> Callable[[str], pd.DataFrame]:
    """The series of the case run without a kill, per engine (run once each)."""
    runs: dict[str, pd.DataFrame] = {}

    def series(engine: str) -> pd.DataFrame:
        if engine not in runs:
            case = copy(packed, packed.parent / f"uninterrupted-{engine}")
            for args in (("run", str(case), "--engine", engine), ("analyze", str(case))):
                result = collapse(*args)
                assert result.returncode == 0, result.stderr[-3000:]
            runs[engine] = pd.read_csv(case / "post/series.csv")
        return runs[engine]

    return series


def killed_after_a_write(case: Path, pause: float, resume: bool, writes: int = 1, engine: str = "builtin") -> None:
    """Start `collapse run` (or --resume), wait until it has written `writes` resume points past the one it
    started from and `pause` s more, and SIGKILL it and its solvers; fails if the run finished first."""
    before = checkpoints.resume_point(case)
    interval = coupled_scene().end_time / WRITES
    goal = (before.time if before is not None else 0.0) + (writes - 0.5) * interval
    args = ["run", str(case), "--engine", engine, *(["--resume"] if resume else [])]
    process = subprocess.Popen([str(COLLAPSE), *args], start_new_session=True, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 300

    def written() -> bool:
        point = checkpoints.resume_point(case)
        return point is not None and point.time > goal

    while process.poll() is None and time.time() < deadline and not written():
        time.sleep(0.02)
    time.sleep(pause)
    assert process.poll() is None, f"the run ended before the kill: {process.stderr.read()[-2000:]}"
    kill(process)


def assert_resumable_and_readable(case: Path, engine: str) -> None:
    """A resume point and `collapse analyze` works; on the built-in coupler every time folder is whole (each
    field with a value per cell: they are renamed into place), where cfdemSolverPiso writes its in place."""
    horizon = solver_horizon(case) if engine == "cfdem" else None
    assert checkpoints.resume_point(case, horizon) is not None
    if engine == "builtin":
        n_cells = cfd_plan(coupled_scene()).n_cells
        for name in write_times(case):
            for field in ("U", "p", "voidfraction", "Us", "Ksl"):
                assert len(FoamFile(case / "CFD" / name / field)["internalField"]) == n_cells, f"{name}/{field} cut"
    result = collapse("analyze", str(case))
    assert result.returncode == 0, result.stderr[-3000:]


def finish(case: Path, engine: str = "builtin") -> pd.DataFrame:
    for args in (("run", str(case), "--engine", engine, "--resume"), ("analyze", str(case))):
        result = collapse(*args)
        assert result.returncode == 0, result.stderr[-3000:]
    assert json.loads((case / "manifest.json").read_text())["status"] == "finished"
    return pd.read_csv(case / "post/series.csv")


def assert_like(series: pd.DataFrame, uninterrupted: pd.DataFrame) -> None:
    """Every frame, every grain; the collapse as the uninterrupted run's (a resumed fluid starts from its
    written U: the run is not bitwise the same, only as close as the written digits and the contacts allow)."""
    assert series["t"].to_numpy() == pytest.approx(uninterrupted["t"].to_numpy())
    assert (series["n_p"] == uninterrupted["n_p"]).all()
    assert np.abs(series["x_f"] - uninterrupted["x_f"]).max() < 0.25 * coupled_scene().d_p


@pytest.mark.parametrize("engine", ENGINES)
def test_killed_at_random_moments_resumes_from_its_last_whole_write(
    packed: Path, uninterrupted: Callable[[str], pd.DataFrame], tmp_path: Path, engine: str
) -> None:
    case = copy(packed, tmp_path / "killed")
    rng = random.Random(20261218)
    for attempt in range(3):
        # within a few writes of the last one: a fast machine runs the whole case in a few seconds
        killed_after_a_write(case, rng.uniform(0.0, 0.3), resume=attempt > 0, engine=engine)
        assert_resumable_and_readable(case, engine)
    series = finish(case, engine)
    assert [float(name) for name in write_times(case)] == pytest.approx(series["t"].iloc[1:].tolist())  # each once
    assert_like(series, uninterrupted(engine))
    if engine == "builtin":  # each of the 4 runs kept its own LIGGGHTS screen, each with its thermo rows
        screens = sorted((case / "logs").glob("liggghts_coupled*.screen"))
        assert sorted(s.name for s in screens) == sorted(
            f"liggghts_coupled{f'.{k}' if k else ''}.screen" for k in range(4)
        )
        assert all(re.search(r"^\s+Step\s.*\n\s+\d+\s", s.read_text(errors="replace"), re.M) for s in screens)


def test_a_kill_between_the_fields_and_the_checkpoint_resumes_from_the_write_before(
    packed: Path, uninterrupted: Callable[[str], pd.DataFrame], tmp_path: Path
) -> None:
    """The state a kill leaves after CFD/<t>/ and before its DEM checkpoint: the resumed run starts from the
    write before t (its log says so), moves CFD/<t>/ to archive/ (kept, not overwritten) and writes t again."""
    case = copy(packed, tmp_path / "between")
    killed_after_a_write(case, 0.0, resume=False, writes=2)
    newest = checkpoints.resume_point(case)
    assert newest is not None
    newest.checkpoint.unlink()  # as if the kill came before LIGGGHTS wrote it
    before = checkpoints.resume_point(case)
    assert before is not None and before.time < newest.time
    series = finish(case)
    log = (case / "logs").glob("coupler*.log")
    assert any(f"resuming at t = {before.time:g} s" in f.read_text() for f in log)
    set_aside = list((case / ARCHIVE).glob(f"*/CFD/{newest.fields.name}/U"))
    assert len(set_aside) == 1
    assert [float(name) for name in write_times(case)] == pytest.approx(series["t"].iloc[1:].tolist())  # each once
    assert_like(series, uninterrupted("builtin"))
