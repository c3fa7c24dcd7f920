"""The cfdem engine on the real cfdemSolverPiso (built by `make cfdem`): a short immersed collapse, serial and on
2 MPI ranks, interrupted and resumed, analysed; and the built-in coupler from the same packing beside it.

Skipped, saying so, where CFDEMcoupling is not built. The scene is the inertial preset at h_i = 6 d_p with
E x0.01 (~250 grains on a base, 1 inertial time t_I = 250 CFD steps), the scene of the built-in coupler's
2-rank test (tests/coupler/test_parallel_collapse.py).
"""

from __future__ import annotations

import json
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd
import pytest
from foamlib import FoamFile

from cfdem_collapse.case.cfd import cfd_plan
from cfdem_collapse.case.checkpoints import checkpoint_at, resume_point
from cfdem_collapse.case.paths import ARCHIVE, PACKING
from cfdem_collapse.case.render import render_case
from cfdem_collapse.run.cfdem_build import SOLVER, find_solver
from cfdem_collapse.run.engines import solver_horizon
from cfdem_collapse.scene import presets
from cfdem_collapse.scene.definition import Scene
from cfdem_collapse.scene.scaling import G
from tests.conftest import COLLAPSE, collapse, interruptible, liggghts
from tests.run.test_faults import kill

pytestmark = [
    pytest.mark.solver,
    pytest.mark.skipif(find_solver() is None, reason="CFDEMcoupling is not built here (`make cfdem`)"),
]

CFD_STEPS = 250
N_FRAMES = 5


def latest_time(case: Path) -> tuple[float, Path | None]:
    """The newest CFD time folder of a cfdem run with a U field (time 0 and None: none)."""
    best: tuple[float, Path | None] = (0.0, None)
    for path in (case / "CFD").iterdir():
        try:
            t = float(path.name)
        except ValueError:
            continue
        if path.is_dir() and t > best[0] and (path / "U").exists():
            best = (t, path)
    return best


def short_scene(n_procs: int = 1, cfd_steps: int = CFD_STEPS, n_frames: int = N_FRAMES) -> Scene:
    scene = presets.preset("inertial", "M", 6).replace(particles={"youngs_modulus": 2.5e6})
    end = cfd_steps * cfd_plan(scene).dt
    return scene.replace(name=f"IM-np{n_procs}", numerics={"end_time": end, "n_frames": n_frames, "n_procs": n_procs})


@pytest.fixture(scope="module")
def packing(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The packing restart every case of this module starts from (LIGGGHTS, serial)."""
    case = tmp_path_factory.mktemp("cfdem") / "packing"
    render_case(short_scene(), case)
    liggghts(case / "DEM", "-in", "in.liggghts_init")
    return case / PACKING


def prepared(folder: Path, packing: Path, n_procs: int = 1, scene: Scene | None = None) -> Path:
    """A rendered case with the module's packing in place (so only the coupled run is left)."""
    render_case(scene or short_scene(n_procs), folder)
    (folder / PACKING).parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(packing, folder / PACKING)
    return folder


def run_and_analyze(case: Path, *extra: str) -> pd.DataFrame:
    for args in (("run", str(case), *extra), ("analyze", str(case))):
        result = collapse(*args)
        assert result.returncode == 0, (result.stdout + result.stderr)[-3000:]
    return pd.read_csv(case / "post/series.csv")


class AnalysedRun(NamedTuple):
    """A finished case and its post/series.csv."""

    case: Path
    series: pd.DataFrame


@pytest.fixture(scope="module")
def serial(packing: Path, tmp_path_factory: pytest.TempPathFactory) -> AnalysedRun:
    case = prepared(tmp_path_factory.mktemp("serial") / "IM", packing)
    return AnalysedRun(case, run_and_analyze(case, "--engine", "cfdem"))


def test_serial_run_is_a_collapse(serial: AnalysedRun) -> None:
    case, series = serial.case, serial.series
    manifest = json.loads((case / "manifest.json").read_text())
    assert manifest["engine"] == "cfdem" and manifest["status"] == "finished"
    assert "OPENFOAM=1912" in manifest["versions"]["openfoam"]
    solver = next(c for c in manifest["commands"] if c["name"] == "cfdemSolverPiso")
    assert solver["exit_status"] == 0 and "-parallel" not in solver["argv"]
    log = Path(solver["log"]).read_text()
    assert log.count("\nTime = ") == CFD_STEPS and "End" in log
    scene = short_scene()
    assert len(series) == N_FRAMES + 1 and series["n_p"].nunique() == 1  # every frame, every grain kept
    assert series["x_f"].iloc[-1] - series["x_f"].iloc[0] > 0.5 * scene.d_p  # the front has advanced
    energy = series["Ekx_p"] + series["Eky_p"]
    assert 1e-3 * series["E0"].iloc[-1] < energy.iloc[-1] < series["E0"].iloc[-1]  # moving, bounded by E_0
    assert series["Ekx_f"].iloc[-1] > 0  # the fluid energies come from cfdemSolverPiso's U fields
    # the base's excess pore pressure from cfdemSolverPiso's p (kinematic, times rho_f): the fluid answers the
    # moving grains, and by less than the whole column's buoyant weight per area
    assert scene.fluid is not None
    weight = 0.6 * (scene.particles.rho_p - scene.fluid.rho_f) * G * scene.h_i
    p_e = series["p_e"].iloc[1:]
    assert p_e.notna().all() and 0 < p_e.abs().max() < weight, (p_e.abs().max(), weight)
    assert (case / "figures/pore_pressure.png").exists()
    assert (case / "figures/kinetic_energy.png").exists() and (case / "figures/snapshots.png").exists()
    # a DEM checkpoint at every write time, named as CFD's time folders are (the pairs --resume chooses from)
    assert all((case / checkpoint_at(t)).is_file() for t in series["t"].iloc[1:])


def test_two_ranks_follow_one(serial: AnalysedRun, packing: Path, tmp_path: Path) -> None:
    """decomposePar, mpirun -np 2 cfdemSolverPiso -parallel, reconstructPar: the same collapse as one rank
    (not bitwise: the ranks sum the contacts and the cell fields in another order)."""
    case = prepared(tmp_path / "IM2", packing, n_procs=2)
    series = run_and_analyze(case, "--engine", "cfdem", "--np", "2")
    manifest = json.loads((case / "manifest.json").read_text())
    names = [c["name"] for c in manifest["commands"]]
    assert names[-3:] == ["decomposePar", "cfdemSolverPiso", "reconstructPar"]
    assert (case / "CFD/processor1").is_dir()
    one = serial.series
    assert series["n_p"].iloc[-1] == one["n_p"].iloc[-1]
    d_p = short_scene().d_p
    assert np.abs(series["x_f"] - one["x_f"]).max() < 0.5 * d_p
    e1, e2 = (s["Ekx_p"] + s["Eky_p"] for s in (one, series))
    assert e2.iloc[-1] == pytest.approx(e1.iloc[-1], rel=0.1)


def test_interrupted_run_resumes_from_cfdem_checkpoint(serial: AnalysedRun, packing: Path, tmp_path: Path) -> None:
    case = prepared(tmp_path / "IM", packing)
    process = interruptible(
        [str(COLLAPSE), "run", str(case), "--engine", "cfdem"], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    deadline = time.time() + 300
    while resume_point(case) is None and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(0.5)  # past the first write time
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode != 0 and "--resume" in stderr
    assert json.loads((case / "manifest.json").read_text())["status"] == "interrupted"
    written, where = latest_time(case)
    assert where is not None and written < short_scene().end_time  # stopped part-way, after a write

    series = run_and_analyze(case, "--engine", "cfdem", "--resume")
    manifest = json.loads((case / "manifest.json").read_text())
    assert manifest["status"] == "finished"
    resumed = [c for c in manifest["commands"] if c["name"] == "cfdemSolverPiso"][-1]
    first = re.search(r"^Time = (\S+)", Path(resumed["log"]).read_text(), re.M)
    assert first is not None and float(first.group(1)) > written  # it went on from the last write, not from 0
    one = serial.series
    assert len(series) == len(one) and series["n_p"].iloc[-1] == one["n_p"].iloc[-1]
    # the restart carries the grains exactly and the fluid to its 10 written digits
    assert np.abs(series["x_f"] - one["x_f"]).max() < 0.25 * short_scene().d_p


def test_killed_while_writing_a_time_resumes_from_the_write_before(
    serial: AnalysedRun, packing: Path, tmp_path: Path
) -> None:
    """SIGKILL after the second write time; then the state a kill during cfdemSolverPiso's write of its newest
    time t leaves is made from that real output: t's U cut, the log ending in step t. --resume passes t over
    (its log has not passed it), starts from the write before, moves t's outputs to archive/ and finishes the
    run with every frame."""
    case = prepared(tmp_path / "IM", packing)
    process = subprocess.Popen(
        [str(COLLAPSE), "run", str(case), "--engine", "cfdem"], start_new_session=True, stderr=subprocess.PIPE
    )

    def two_whole_writes() -> bool:  # a checkpoint can exist before its time folder is written: count whole ones
        newest = resume_point(case)
        return newest is not None and resume_point(case, newest.time) is not None

    deadline = time.time() + 300
    while not two_whole_writes() and process.poll() is None and time.time() < deadline:
        time.sleep(0.1)
    kill(process)
    newest = resume_point(case)
    assert newest is not None
    u = newest.fields / "U"
    u.write_bytes(u.read_bytes()[: u.stat().st_size // 2])
    log = case / "logs" / f"{SOLVER}.log"
    lines = log.read_text().splitlines(keepends=True)
    step = next(i for i, line in enumerate(lines) if line.strip() == f"Time = {newest.fields.name}")
    after = next((i for i in range(step + 1, len(lines)) if lines[i].startswith("Time = ")), len(lines))
    log.write_text("".join(lines[:after]))
    before = resume_point(case, solver_horizon(case))
    assert before is not None and before.time < newest.time
    series = run_and_analyze(case, "--engine", "cfdem", "--resume")
    assert json.loads((case / "manifest.json").read_text())["status"] == "finished"
    assert len(list((case / ARCHIVE).glob(f"*/CFD/{newest.fields.name}/U"))) == 1  # set aside, not overwritten
    one = serial.series
    assert len(series) == len(one) and series["n_p"].iloc[-1] == one["n_p"].iloc[-1]
    assert np.abs(series["x_f"] - one["x_f"]).max() < 0.25 * short_scene().d_p


#: The lifted column's speed (m/s): the grains are moved, not integrated, so both engines see the same grains.
LIFT = 2e-3
LIFT_STEPS = 50


def lifted_column(folder: Path, packing: Path, engine: str) -> tuple[float, float]:
    """The packed column lifted at LIFT through the water for LIFT_STEPS CFD steps (LIGGGHTS' fix move instead
    of nve/sphere); the fluid's momentum source from the grains, sum_c Ksl V_c (Us - U)_y (N), and the pressure
    under the column's middle minus that at the far end of the base (Pa), at the end."""
    case = prepared(folder, packing, scene=short_scene(cfd_steps=LIFT_STEPS, n_frames=2))
    script = case / "DEM/in.liggghts_run"
    integrated = "fix             integr flowing nve/sphere"
    assert integrated in script.read_text()
    script.write_text(script.read_text().replace(integrated, f"fix integr flowing move linear 0.0 {LIFT} 0.0"))
    result = collapse("run", str(case), "--engine", engine)
    assert result.returncode == 0, result.stderr[-3000:]
    ctx = cfd_plan(short_scene())
    _, last = latest_time(case)
    assert last is not None
    field = {name: np.asarray(FoamFile(last / name)["internalField"], float) for name in ("U", "p", "Ksl", "Us")}
    source = float(np.sum(field["Ksl"] * ctx.cell_size**3 * (field["Us"][:, 1] - field["U"][:, 1])))
    p = field["p"].reshape(ctx.nz, ctx.ny, ctx.nx) * ctx.rho_f  # blockMesh order: x fastest
    column = round(short_scene().l_i / ctx.cell_size) // 2
    return source, float(p[:, 0, column].mean() - p[:, 0, -1].mean())


def test_lifted_column_fluid_builtin_and_cfdem(packing: Path, tmp_path: Path) -> None:
    """The same grains, moved the same way: the fluids of the two engines. Measured: here (h_i = 6 d_p) the built-in
    coupler's momentum source is 17% above cfdemSolverPiso's and its base suction 2.5% deeper; at h_i = 10 d_p 11-14%
    and 4-12% over the first 200 steps (docs/validation.md). The bound holds the
    two within that measured difference of their fluid discretisations (staggered against collocated cells)."""
    builtin = lifted_column(tmp_path / "builtin", packing, "builtin")
    cfdem = lifted_column(tmp_path / "cfdem", packing, "cfdem")
    for source, suction in (builtin, cfdem):
        assert source > 0 and suction < 0  # the grains push the fluid up and draw it in under the column
    assert 0.9 < builtin[0] / cfdem[0] < 1.25
    assert 0.9 < builtin[1] / cfdem[1] < 1.2
