"""The three forms of d(alpha_f)/dt (fluid.ddt_voidfraction) on a short immersed collapse, built-in coupler.

``off`` (the default) solves div(alpha_f u_f) = 0; ``a`` and ``b`` put the grains' displacement into the
pressure equation (J19 eq. C.1b), ``a`` as the divergence of their volume flux, ``b`` as the change of
the voidfraction. The log's ``continuity R of ddt(alpha) S`` per CFD step gives the residual as solved
and the mean |d(alpha_f)/dt| it holds.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cfdem_collapse.case.cfd import cfd_plan
from cfdem_collapse.case.render import render_case
from cfdem_collapse.scene import presets
from tests.conftest import collapse, liggghts

pytestmark = pytest.mark.solver

CFD_STEPS = 150


@pytest.fixture(scope="module")
def packing(tmp_path_factory: pytest.TempPathFactory) -> Path:
    case = tmp_path_factory.mktemp("packing") / "case"
    render_case(presets.preset("inertial", "M", 6).replace(particles={"youngs_modulus": 2.5e6}), case)
    liggghts(case / "DEM", "-in", "in.liggghts_init")
    return case / "DEM/post/packing.restart"


@pytest.mark.parametrize("form", ["off", "a", "b"])
def test_continuity_form(form: str, packing: Path, tmp_path: Path) -> None:
    scene = presets.preset("inertial", "M", 6).replace(particles={"youngs_modulus": 2.5e6})
    scene = scene.replace(fluid={"ddt_voidfraction": form})
    scene = scene.replace(numerics={"end_time": CFD_STEPS * cfd_plan(scene).dt, "n_frames": 3})
    case = tmp_path / "case"
    render_case(scene, case)
    (case / "DEM/post").mkdir(parents=True, exist_ok=True)
    shutil.copy(packing, case / "DEM/post/packing.restart")
    for command in (("run", str(case), "--engine", "builtin"), ("analyze", str(case))):
        result = collapse(*command)
        assert result.returncode == 0, result.stderr[-3000:]
    series = pd.read_csv(case / "post/series.csv")
    assert series["x_f"].iloc[-1] - series["x_f"].iloc[0] > 0.3 * scene.d_p  # the column moves
    steps = re.findall(r"continuity (\S+) of ddt\(alpha\) (\S+)", (case / "logs/coupler.log").read_text())
    residual, source = np.array(steps, dtype=float).T
    assert len(steps) == CFD_STEPS and np.isfinite(residual).all()
    if form == "off":
        assert (source == 0).all()  # the fluid is not told that the grains move
        return
    moving = source > 1e-3 * source.max()
    assert moving.sum() > CFD_STEPS / 2  # the grains' displacement drives the pressure
    assert (residual[moving] < 1e-3 * source[moving]).all()  # and the fluid makes way, to the solver's tolerance
