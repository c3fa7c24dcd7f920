"""Hard cases stay numerically stable (the cases users report crashing), on the built-in coupler.

Each runs `collapse run --engine builtin` for a fixed horizon at h_i = 6 d_p
and is checked for: no NaN, particle count conserved, E_k (grains + fluid)
<= E_0, voidfraction within [alphaMin, 1], a bounded continuity error. A
genuinely unstable scene (DEM step above the Rayleigh limit) is refused
before anything runs.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cfdem_collapse.case.cfd import cfd_plan
from cfdem_collapse.case.paths import DUMP_DIR
from cfdem_collapse.case.render import render_case
from cfdem_collapse.output.dumps import read_frames
from cfdem_collapse.output.foam_fields import foam_times, read_field
from cfdem_collapse.scene import presets, scaling
from cfdem_collapse.scene.definition import Scene
from tests.conftest import collapse, liggghts

pytestmark = pytest.mark.solver

RESOLUTION = 6
CFD_STEPS = 150


def fast_response() -> Scene:
    """Grains whose Stokes response time is a tenth of the coupling step T_c = N dt_DEM."""
    base = presets.preset("viscous", "M", RESOLUTION)
    t_c = base.numerics.coupling_interval * base.dt
    mu = base.particles.rho_p * base.d_p**2 / (18 * t_c / 10)
    return base.replace(name="tau_p=Tc/10", fluid={"mu_f": mu})


def dense() -> Scene:
    """CFD cells of one grain diameter: the column's cells fill beyond 1 - alphaMin."""
    return presets.preset("inertial", "M", RESOLUTION).replace(name="dense", numerics={"cell_size": 1.0})


HARD = {
    "VS": lambda: presets.preset("viscous", "S", RESOLUTION),
    "VL": lambda: presets.preset("viscous", "L", RESOLUTION),
    "fast-response": fast_response,
    "dense": dense,
}
#: Cases with the same grains share one packing (the packing does not depend on the fluid or the mesh).
PACKING_OF = {"VS": "VS", "VL": "VL", "fast-response": "M", "dense": "M"}


@pytest.fixture(scope="module")
def packings(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("packings")
    out = {}
    for key, scene in (("VS", HARD["VS"]()), ("VL", HARD["VL"]()), ("M", fast_response())):
        render_case(scene, root / key)
        liggghts(root / key / "DEM", "-in", "in.liggghts_init")
        out[key] = root / key / "DEM/post/packing.restart"
    return out


@pytest.mark.parametrize("name", list(HARD))
def test_hard_case_is_stable(name: str, packings: dict[str, Path], tmp_path: Path) -> None:
    scene = HARD[name]()
    ctx = cfd_plan(scene)
    scene = scene.replace(numerics={"end_time": CFD_STEPS * ctx.dt, "n_frames": 5})
    if name == "fast-response":
        tau_p = scaling.tau_viscous(scene.d_p, scene.particles.rho_p, scene.fluid.mu_f)
        assert tau_p == pytest.approx(ctx.dt / 10, rel=1e-6)
    case = tmp_path / "case"
    render_case(scene, case)
    (case / "DEM/post").mkdir(parents=True, exist_ok=True)
    shutil.copy(packings[PACKING_OF[name]], case / "DEM/post/packing.restart")
    result = collapse("run", str(case), "--engine", "builtin")
    assert result.returncode == 0, result.stderr[-3000:]
    versions = json.loads((case / "manifest.json").read_text())["versions"]
    assert versions["openfoam"].startswith("OPENFOAM=1912")  # from blockMesh's banner
    result = collapse("analyze", str(case))
    assert result.returncode == 0, result.stderr[-3000:]

    frames = list(read_frames(case / DUMP_DIR))
    assert all(np.isfinite(f.data).all() for f in frames)
    series = pd.read_csv(case / "post/series.csv")
    assert series["n_p"].nunique() == 1
    energy = series[["Ekx_p", "Eky_p", "Ekx_f", "Eky_f"]].sum(axis=1)
    assert np.isfinite(energy).all() and (energy <= series["E0"]).all()

    cfd = case / "CFD"
    times = [t for t in foam_times(cfd) if t.time > 0]
    assert times
    eps_min = 1.0
    for t in times:
        eps = read_field(cfd, "voidfraction", t)
        u = read_field(cfd, "U", t)
        assert np.isfinite(u).all()
        assert eps.min() >= ctx.alpha_min - 1e-12 and eps.max() <= 1.0 + 1e-12
        eps_min = min(eps_min, eps.min())
    if name == "dense":
        assert eps_min == pytest.approx(ctx.alpha_min)  # the case really reaches alphaMin
    log = (case / "logs/coupler.log").read_text()
    continuity = [float(x) for x in re.findall(r"continuity (\S+)", log)]
    assert len(continuity) == CFD_STEPS and max(continuity) < 1e-6


def test_unstable_scene_is_refused_before_running(tmp_path: Path) -> None:
    scene = presets.preset("viscous", "S", RESOLUTION)
    toml = scene.to_toml().replace("[numerics]\n", f"[numerics]\ndt = {3 * scene.step_limit.limit}\n")
    path = tmp_path / "unstable.toml"
    path.write_text(toml)
    result = collapse("run", "--scene", str(path), "--out", str(tmp_path / "c"))
    assert result.returncode == 2
    assert "numerics.dt" in result.stderr and "stability limit" in result.stderr and "Rayleigh" in result.stderr
    assert not (tmp_path / "c").exists()
