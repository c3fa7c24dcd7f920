"""The built-in coupler against the real cfdemSolverPiso on CFDEMcoupling's own verification case.

settlingTestMPI (tutorials/cfdemSolverPiso of the CFDEMcoupling-PUBLIC tree `make cfdem` built from),
run unmodified by cfdemSolverPiso, and the built-in coupler's settling scene (coupled_scenes.settle: the
tutorial's 10 x 50 x 10 mm box of 2.5 mm cells) with the tutorial's sphere and fluid, both held against the
Di Felice terminal velocity integrated here. The tutorial hands the DEM an explicit drag (couple/cfd/force,
modelType B), the built-in an implicit one (couple/cfd/force/implicit); for one sphere in a cell 32 000 times
its volume (eps = 1) the two models agree, and at terminal velocity the drag treatment does not matter.
Skipped, saying so, where CFDEMcoupling is not built. ErgunTestMPI's bed on both engines lives with the
built-in's bed tests (tests/coupler/test_verification.py), whose bed and runs it shares.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from cfdem_collapse.run.cfdem_build import find_solver
from cfdem_collapse.run.solver_env import foam_env
from tests.conftest import foam
from tests.coupler.coupled_scenes import settle
from tests.coupler.test_verification import difelice_ode

SOLVER = find_solver()
#: CFDEM's tutorial, in the tree the solver was built from (None: not built here, or a user's own installation).
TUTORIAL = SOLVER.source / "tutorials/cfdemSolverPiso/settlingTestMPI" if SOLVER and SOLVER.source else None
pytestmark = [
    pytest.mark.solver,
    pytest.mark.liggghts_library,
    pytest.mark.skipif(
        TUTORIAL is None or not TUTORIAL.is_dir(), reason="no CFDEMcoupling build with its tutorials (`make cfdem`)"
    ),
]

#: settlingTestMPI's sphere and fluid (DEM/in.liggghts_run, CFD/constant/transportProperties, CFD/0/rho).
D, RHO_P, RHO_F, NU = 1e-4, 3000.0, 10.0, 1e-5
#: The tutorial's end time (CFD/system/controlDict); the sphere, 25 mm above the floor, lands just after it.
T_END = 0.15


def cfdem_settling(folder: Path) -> tuple[np.ndarray, np.ndarray]:
    """Run settlingTestMPI with cfdemSolverPiso (serial); times and vertical velocities of its sphere."""
    assert SOLVER is not None and TUTORIAL is not None
    case = folder / "settlingTestMPI"
    shutil.copytree(TUTORIAL, case)
    (case / "DEM/post/restart").mkdir(parents=True)
    foam(case / "CFD", "blockMesh")
    env = {**foam_env(), **SOLVER.env(), "PWD": str(case / "CFD")}
    result = subprocess.run(
        [str(SOLVER.executable)], cwd=case / "CFD", env=env, capture_output=True, text=True, timeout=600, check=False
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-2000:]
    data = np.loadtxt(case / "DEM/post/velocity.txt", comments="#")  # fix print: time vx vy vz
    return data[:, 0], data[:, 2]


def test_settling_test_terminal_velocity_builtin_and_cfdem(tmp_path: Path) -> None:
    t_cfdem, v_cfdem = cfdem_settling(tmp_path)
    builtin = settle(tmp_path, D, RHO_P, RHO_F, NU, t_end=0.12, dt_dem=1e-5, interval=100)
    reference = difelice_ode(D, RHO_P, RHO_F, NU, np.linspace(0.0, 0.12, 121))
    terminal = reference[-1]  # -0.129 m/s: Re_p = 1.3, tau_p ~ 17 ms, at terminal velocity from ~0.08 s
    assert 1 < D * -terminal / NU < 2
    late_cfdem = v_cfdem[(t_cfdem > 0.08) & (t_cfdem <= 0.12)]
    late_builtin = builtin["vy"][(builtin["t"] > 0.08) & (builtin["t"] <= 0.12)]
    assert late_cfdem.size > 10 and late_builtin.size > 10
    assert np.abs(late_cfdem / terminal - 1).max() < 0.02
    assert np.abs(late_builtin / terminal - 1).max() < 0.02
    assert abs(late_builtin.mean() / late_cfdem.mean() - 1) < 0.01
    # the transient: both follow the integrated Di Felice curve
    for t, v in ((t_cfdem, v_cfdem), (builtin["t"], builtin["vy"])):
        early = (t > 0) & (t <= 0.05)
        assert np.abs(v[early] - np.interp(t[early], np.linspace(0.0, 0.12, 121), reference)).max() < 0.05 * -terminal
