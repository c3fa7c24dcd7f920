"""Cost of one `FluidSolver.step` with coupled-like input (single-threaded BLAS): the matrix-free solver
against the assembled-matrix reference (tests/coupler/csr_reference_fluid.py, the solver before issue 7:
scipy CSR operators, pyamg smoothed-aggregation-preconditioned CG), in the same run.

Meshes 25x14x5 (1750 cells, h = 12 mm, h_i = 10 d_p) and 75x40x5 (15000 cells, h = 4 mm, the paper's
IM mesh) of the collapse scene (closed box, periodic z; ``ddt_alpha=False`` and the other settings of
the coupler's engine), dt = 9.85e-6 s, nu = 1e-6 m^2/s, rho = 1000 kg/m^3. Coupled-like fields: a
packed column (alpha in [0.4, 1], Ksl up to 1e5 kg m^-3 s^-1, Us ~ 0.1 m/s) that drifts a little every
step, as alpha, Ksl and Us do between coupling steps. Prints ms/step (median over the steps after the
first 5) as wall time and as CPU time of this process (the machine may be shared: CPU time is what
the step costs), the new solver's split (momentum predictor / pressure solves / the rest of the
correctors), the CG iterations per corrector, and the largest differences of U and p between the two.
Both solve tightly (controls.TIGHT, 2 correctors). A third run solves as the coupler's engine does, to
the rendered case's system/fvSolution (cfdemSolverPiso's: 4 correctors, p tolerance 1e-7 relTol 0.05,
pFinal relTol 0, U 1e-7): its cost, and its differences to the tight solve. A fourth solves the same with
`piso.PisoSolver` on the box's own axes (z, the periodic width of 5 cells, innermost) instead of
`FluidSolver`'s reversed ones (x innermost): what the layout is worth. A fifth solves it kernel by kernel
(tests/coupler/kernel_by_kernel_fluid.py: each kernel called from Python, NumPy between them, the same bits):
what compiling the step into its three stages (`fluid.stages`) is worth. The split of the case's solve is by
stage: momentum predictor, pressure operator, correctors (with the CG solves).

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_fluid_step.py [--steps 200]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the tests package, for the reference solver

from cfdem_collapse.case.render import render_case  # noqa: E402
from cfdem_collapse.coupler import fluid as fluid_mod  # noqa: E402
from cfdem_collapse.coupler.fluid.controls import from_fv_solution  # noqa: E402
from cfdem_collapse.coupler.fluid.piso import PisoSolver  # noqa: E402
from cfdem_collapse.coupler.fluid.solver import reversed_boundaries  # noqa: E402
from cfdem_collapse.scene import presets  # noqa: E402
from tests.coupler import csr_reference_fluid as reference_mod  # noqa: E402
from tests.coupler.kernel_by_kernel_fluid import KernelByKernelSolver  # noqa: E402

MESHES = [(25, 14, 5), (75, 40, 5)]
DT, NU, RHO, L = 9.85e-6, 1e-6, 1000.0, 0.3


def inputs(shape, n_steps: int, seed: int = 0):
    """Per-step (alpha, alpha_old, ksl, us): a packed column x < L/3 with noise, drifting slowly."""
    rng = np.random.default_rng(seed)
    h = L / shape[0]
    ax = [(np.arange(n) + 0.5) * h for n in shape]
    X, Y, _Z = np.meshgrid(*ax, indexing="ij")
    noise = rng.random(shape)
    out, old = [], None
    for k in range(n_steps):
        front = L / 3 + 2e-5 * k  # the column front creeps forward
        packed = 1.0 / (1.0 + np.exp((X - front) / (0.5 * h)))
        alpha = np.clip(1.0 - 0.58 * packed + 0.1 * packed * np.sin(noise * 6.28 + 1e-3 * k), 0.4, 1.0)
        ksl = 1e5 * (1.0 - alpha) / 0.6
        us = np.zeros(shape + (3,))
        us[..., 0] = 0.1 * (1.0 - alpha) / 0.6 * (1.0 + 0.1 * np.sin(Y / 0.05 + 1e-3 * k))
        us[..., 1] = -0.05 * (1.0 - alpha) / 0.6
        out.append((alpha, alpha if old is None else old, ksl, us))
        old = alpha
    return h, out


class KernelByKernelFluid(fluid_mod.FluidSolver):
    """`FluidSolver` with the kernel-by-kernel step underneath (the stages' baseline, on the same reversed axes)."""

    def __init__(self, shape, h, nu, rho, dt, boundaries=None, **options) -> None:
        super().__init__(shape, h, nu, rho, dt, boundaries, **options)
        self.solver = KernelByKernelSolver(
            self.N[::-1], h, nu, rho, dt=dt, boundaries=reversed_boundaries(self.bc), **options
        )


def run(mod, shape, n_steps: int, solver_class=None, **options):
    """(solver, last report, wall times, CPU times, reports) of n_steps steps (`solver_class`: mod.FluidSolver)."""
    h, steps = inputs(shape, n_steps)
    solver = (solver_class or mod.FluidSolver)(
        shape, h, NU, RHO, DT, mod.Boundaries.scene_box(), ddt_alpha=False, **options
    )
    wall, cpu, reports = [], [], []
    for a, a0, k, us in steps:
        t0, c0 = time.perf_counter(), time.process_time()
        rep = solver.step(a, a0, k, us)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        reports.append(rep)
    return solver, rep, wall, cpu, reports


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=200)
    args = ap.parse_args()
    case = Path(tempfile.mkdtemp()) / "IM"
    render_case(presets.preset("inertial", "M", 10), case)
    case_controls = from_fv_solution(case / "CFD/system/fvSolution")
    shutil.rmtree(case.parent)
    for shape in MESHES:
        res = {}
        runs = (
            ("matrix-free", fluid_mod, None, {}),
            ("reference", reference_mod, None, {}),
            ("case fvSol.", fluid_mod, None, {"controls": case_controls}),
            ("box order", fluid_mod, PisoSolver, {"controls": case_controls}),
            ("kernel-wise", fluid_mod, KernelByKernelFluid, {"controls": case_controls}),
        )
        for name, mod, solver_class, options in runs:
            solver, rep, wall, cpu, reports = run(mod, shape, args.steps, solver_class, **options)
            res[name] = (solver, statistics.median(wall[5:]), statistics.median(cpu[5:]))
            print(
                f"{name:11s} {shape[0]}x{shape[1]}x{shape[2]} ({np.prod(shape)} cells): "
                f"wall {res[name][1] * 1e3:.2f} ms/step, CPU {res[name][2] * 1e3:.2f} ms/step, "
                f"first step {wall[0] * 1e3:.0f} ms; p it {rep.pressure_iterations}, U it {rep.momentum_iterations}, "
                f"continuity {rep.continuity_error:.2e}",
                flush=True,
            )
            if mod is fluid_mod:
                split = [statistics.median(getattr(r, f) for r in reports[5:]) * 1e3 for f in SPLIT]
                print(
                    "            wall split: " + ", ".join(f"{f} {t:.2f} ms" for f, t in zip(SPLIT, split, strict=True))
                )
        for other in ("box order", "kernel-wise"):
            print(f"    {other} / case fvSol.: wall {res[other][1] / res['case fvSol.'][1]:.2f}x, "
                  f"CPU {res[other][2] / res['case fvSol.'][2]:.2f}x")  # fmt: skip
        for other, base in (("reference", "matrix-free"), ("matrix-free", "case fvSol.")):
            (a, wa, ca), (b, wb, cb) = res[base], res[other]
            du = max(np.abs(a.uf[c] - b.uf[c]).max() for c in range(3))
            umax = max(np.abs(b.uf[c]).max() for c in range(3))
            dp = np.abs(a.p - b.p).max()
            print(
                f"    {other} / {base}: wall {wb / wa:.2f}x, CPU {cb / ca:.2f}x; after {args.steps} steps "
                f"max|dU| {du:.2e} (max|U| {umax:.2e}), max|dp| {dp:.2e} (max|p| {np.abs(b.p).max():.2e})"
            )


SPLIT = ("momentum_time", "pressure_time", "corrector_time")

if __name__ == "__main__":
    main()
