"""The compiled stages of the PISO step (`stages`) and the coupling fields u, grad p, div(tau) (`cell_fields`)
against the same step kernel by kernel and those fields in NumPy (the oracle).

Both run the same floating-point operations in the same order, so the state after every step must be the
same to the last bit, on every kind of box: closed (the pressure's reference cell, the right-hand side's mean
removed), with an inlet and an outlet, periodic axes; model A and B; each convection scheme; the transpose
term on and off; each continuity form; with and without an explicit force.
"""

from __future__ import annotations

import numpy as np
import pytest

from cfdem_collapse.coupler.fluid import Boundaries, Inlet, Outlet, Periodic, Wall
from cfdem_collapse.coupler.fluid.controls import TIGHT, Convergence, SolverControls
from cfdem_collapse.coupler.fluid.piso import PisoSolver

from .kernel_by_kernel_fluid import KernelByKernelSolver

#: cfdemSolverPiso's tutorial controls, as the coupler renders them
CASE = SolverControls(p=Convergence(1e-7, 0.05), p_final=Convergence(1e-7), u=Convergence(1e-7), n_correctors=4)
CLOSED = Boundaries()  # walls, periodic z
FLUIDISED = Boundaries(bottom=Inlet((0.0, 2e-3, 0.0), alpha=0.9), top=Outlet(0.1))
SHEARED = Boundaries(left=Periodic(), right=Periodic(), bottom=Wall(), top=Wall((0.01, 0.0, 0.0)))

CASES = {
    "closed, model A, limitedLinear": (CLOSED, {"controls": CASE, "ddt_alpha": False}, "b"),
    "fluidised, model B, upwind, no transpose": (
        FLUIDISED,
        {"model_type": "B", "convection": "upwind", "transpose": False},
        "force",
    ),
    "sheared, linear, the grains' flux": (SHEARED, {"convection": "linear", "controls": TIGHT}, "a"),
}


def _inputs(shape: tuple[int, int, int], k: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """A packed lower-left corner whose voidfraction, drag and grain velocity change a little every step."""
    nx, ny, _ = shape
    alpha = np.ones(shape)
    alpha[: nx // 2, : ny // 2] = 0.45 + 0.02 * np.sin(0.3 * k + rng.random((nx // 2, ny // 2, shape[2])))
    us = np.zeros(shape + (3,))
    us[..., 0] = 0.02 * (alpha < 1)
    us[..., 1] = -0.01 * (alpha < 1)
    return {"alpha": alpha, "ksl": 2e5 * (1 - alpha), "us": us}


@pytest.mark.parametrize("name", list(CASES))
def test_the_compiled_stages_step_as_the_kernels_one_by_one(name: str) -> None:
    boundaries, options, extra = CASES[name]
    shape, h, dt = (9, 7, 3), 0.01, 2e-4
    solvers = [cls(shape, h, 1e-6, 1000.0, dt, boundaries, **options) for cls in (PisoSolver, KernelByKernelSolver)]
    rng = np.random.default_rng(5)
    old: np.ndarray | None = None
    for k in range(12):
        fields = _inputs(shape, k, rng)
        fields["alpha_old"] = fields["alpha"] if old is None else old
        if extra == "force":
            fields["f_expl"] = rng.standard_normal(shape + (3,))
        elif extra == "a":  # the grains' flux divergence as d(eps)/dt
            fields["ddt_eps"] = solvers[0].flux_divergence((1 - fields["alpha"])[..., None] * fields["us"])
        old = fields["alpha"]
        reports = [s.step(**fields) for s in solvers]
        new, reference = solvers
        for c in range(3):
            assert np.array_equal(new.uf[c], reference.uf[c]), (k, c)
        assert np.array_equal(new.p, reference.p), k
        assert reports[0].pressure_iterations == reports[1].pressure_iterations
        assert reports[0].momentum_iterations == reports[1].momentum_iterations
        # the diagnostics are sums in another order: equal to round-off
        assert reports[0].continuity_error == pytest.approx(reports[1].continuity_error, rel=1e-9, abs=1e-18)
        assert reports[0].max_cfl == reports[1].max_cfl
        assert np.array_equal(new.div_tau(), reference.div_tau()), k  # the viscous force's field
        assert np.array_equal(new.grad_p(), reference.grad_p()), k  # the pressure gradient force's
        assert np.array_equal(new.u, reference.u), k  # the drag's
    assert max(np.abs(u).max() for u in solvers[0].uf) > 1e-4  # the fluid moved
