"""The built-in coupler solves as the case's system/fvSolution says, with OpenFOAM's stopping rule."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cfdem_collapse.case.cfd import cfd_plan
from cfdem_collapse.case.render import render_case
from cfdem_collapse.coupler.fluid import Boundaries, FluidSolver, kernels
from cfdem_collapse.coupler.fluid.controls import Convergence, from_fv_solution
from cfdem_collapse.scene import presets


def test_the_case_fv_solution_is_read_with_its_includes(tmp_path: Path) -> None:
    scene = presets.preset("inertial", "M", 10)
    render_case(scene, tmp_path / "case")
    controls = from_fv_solution(tmp_path / "case/CFD/system/fvSolution")
    assert controls.p == Convergence(1e-7, 0.05)
    assert controls.p_final == Convergence(1e-7, 0.0)  # pFinal { $p; relTol 0; }: p's tolerance, its own relTol
    assert controls.u == Convergence(1e-7, 0.0)
    assert controls.n_correctors == cfd_plan(scene).n_correctors
    assert [controls.pressure(j) for j in range(controls.n_correctors)][-2:] == [controls.p, controls.p_final]


def _normalised(A, b: np.ndarray, x: np.ndarray, x0: np.ndarray) -> float:
    """OpenFOAM's residual (lduMatrix::solver::normFactor), computed independently with the assembled matrix."""
    a_xbar = A @ np.full(b.size, x0.mean())
    norm = np.abs(A @ x0.ravel() - a_xbar).sum() + np.abs(b.ravel() - a_xbar).sum() + 1e-20
    return float(np.abs(b.ravel() - A @ x.ravel()).sum() / norm)


@pytest.fixture(scope="module")
def pressure_system():
    """The pressure operator of a real step of the scene's box (voidfraction and drag varying)."""
    rng = np.random.default_rng(3)
    shape = (12, 8, 4)
    fluid = FluidSolver(shape, 0.002, 1e-6, 1000.0, 1e-4, Boundaries.scene_box())
    alpha = np.clip(0.7 + 0.3 * rng.standard_normal(shape), 0.4, 1.0)
    fluid.step(alpha, alpha, 1e5 * (1 - alpha), np.zeros(shape + (3,)))
    pressure = fluid.solver._pressure  # on the solver's own (reversed) axes
    b = rng.standard_normal(shape[::-1])
    b -= b.mean()  # a closed box: only a zero-mean right-hand side has a solution
    return pressure, kernels.as_csr(pressure.stencil), b


@pytest.mark.parametrize("until", [Convergence(1e-7), Convergence(1e-12), Convergence(0.0, 0.05)])
def test_pressure_cg_stops_by_openfoams_rule(pressure_system, until: Convergence) -> None:
    solver, A, b = pressure_system
    x0 = np.random.default_rng(5).standard_normal(b.shape)
    x = x0.copy()
    iterations = solver.solve(b, x, until)
    initial = _normalised(A, b, x0, x0)
    final = _normalised(A, b, x, x0)
    assert final < max(until.tolerance, until.rel_tol * initial) * (1 + 1e-6)
    # one iteration fewer would not have done: the rule, not a fixed count, ended the solve
    assert iterations >= 1
    with pytest.raises(RuntimeError, match="did not reach"):
        solver.solve(b, x0.copy(), until, maxiter=iterations - 1)


def test_a_loose_first_corrector_needs_fewer_iterations(pressure_system) -> None:
    solver, _, b = pressure_system
    counts = {}
    for name, until in {"p": Convergence(1e-7, 0.05), "pFinal": Convergence(1e-7, 0.0)}.items():
        x = np.zeros(b.shape)
        counts[name] = solver.solve(b, x, until)
    assert 1 <= counts["p"] < counts["pFinal"]
