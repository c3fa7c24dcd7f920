"""The matrix-free stencils of cfdem_collapse.coupler.fluid equal the assembled operators of the reference.

The reference (csr_reference_fluid.py) is the solver before issue 7: every operator a scipy CSR matrix
built from 1-D difference/interpolation matrices by Kronecker products. For each kind of boundary and
each convection scheme, one step of both solvers from the same state must give the same momentum
matrix and right-hand side and the same pressure matrix (to round-off), and the same velocity and
pressure (to the solvers' tolerances).
"""

from __future__ import annotations

import numpy as np
import pytest

from cfdem_collapse.coupler import fluid
from cfdem_collapse.coupler.fluid import kernels
from tests.coupler import csr_reference_fluid as reference


def _boundaries(mod, kind: str):
    return {
        "scene": mod.Boundaries.scene_box(),
        "bed": mod.Boundaries.bed_inflow(0.01),
        "channel": mod.Boundaries.channel(),
        "moving wall, inlet alpha, outlet p": mod.Boundaries(
            top=mod.Outlet(0.3), left=mod.Inlet((0.01, 0.0, 0.0), alpha=0.8), bottom=mod.Wall((0.02, 0.0, 0.01))
        ),
    }[kind]


def _one_step(mod, kind: str, shape, scheme: str, record: dict | None = None):
    """A solver after one step from a random state (the same for both modules)."""
    rng = np.random.default_rng(7)
    solver = mod.FluidSolver(shape, 0.004, 1e-4, 1000.0, 1e-3, _boundaries(mod, kind), convection=scheme)
    solver.set_velocity(0.01 * rng.standard_normal(shape + (3,)))
    solver.p = rng.standard_normal(shape)  # an old pressure: its gradient enters the predictor
    alpha = np.clip(0.7 + 0.3 * rng.standard_normal(shape), 0.4, 1.0)
    alpha_old = np.clip(alpha + 0.01 * rng.standard_normal(shape), 0.4, 1.0)
    args = (alpha, alpha_old, 1e4 * (1 - alpha), 0.01 * rng.standard_normal(shape + (3,)))
    if record is not None:  # keep the reference's assembled systems as it hands them to its solvers
        solve_momentum, solve_pressure = solver._solve_momentum, solver._psolver.solve

        def momentum(data, diag, b, x, report):
            record["A"], record["b"] = solver._mpat.scipy(data.copy()), b.copy()
            return solve_momentum(data, diag, b, x, report)

        def pressure(pat, data, b, x, rtol, atol):
            record["P"] = pat.scipy(data.copy())
            return solve_pressure(pat, data, b, x, rtol, atol)

        solver._solve_momentum, solver._psolver.solve = momentum, pressure
    solver.step(*args, f_expl=10 * rng.standard_normal(shape + (3,)))
    return solver


def _in_box_order(A, shape):
    """A matrix over a grid stored on reversed axes (C order of shape[::-1]) in the C order of `shape`."""
    reversed_to_box = np.arange(int(np.prod(shape))).reshape(shape).T.ravel()
    order = np.argsort(reversed_to_box)
    return A[order][:, order]


@pytest.mark.parametrize("kind", ["scene", "bed", "channel", "moving wall, inlet alpha, outlet p"])
@pytest.mark.parametrize("scheme", ["linear", "upwind", "limitedLinear"])
def test_stencils_equal_the_assembled_operators(kind: str, scheme: str) -> None:
    shape = (7, 6, 3)
    record: dict = {}
    old = _one_step(reference, kind, shape, scheme, record)
    new = _one_step(fluid, kind, shape, scheme)
    inner = new.solver  # on the box's axes reversed: its component 2 - c is the box's c
    offsets = np.cumsum([0] + [int(np.prod(s)) for s in old.F])
    for c in range(3):
        rows = slice(offsets[c], offsets[c + 1])
        A_old = record["A"][rows, rows]
        A_new = _in_box_order(kernels.as_csr(inner._stencils[2 - c]), old.F[c])
        scale = abs(A_old).max()
        assert abs(A_new - A_old).max() < 1e-12 * scale, (c, abs(A_new - A_old).max() / scale)
        b_old, b_new = record["b"][rows], inner._rhs[2 - c].T.ravel()
        assert np.abs(b_new - b_old).max() < 1e-12 * np.abs(b_old).max()
    P_old, P_new = record["P"], _in_box_order(kernels.as_csr(inner._pressure.stencil), shape)
    assert abs(P_new - P_old).max() < 1e-12 * abs(P_old).max()
    # the solutions agree to the solvers' tolerances (CG: 1e-10 relative residual)
    for c in range(3):
        assert np.abs(new.uf[c] - old.uf[c]).max() < 1e-8 * np.abs(old.uf[c]).max() + 1e-15
    assert np.abs(new.p - old.p).max() < 1e-8 * np.abs(old.p).max()
