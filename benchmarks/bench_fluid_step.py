"""Cost of one `FluidSolver.step` with coupled-like input (single-threaded BLAS).

Meshes 25x14x5 (1750 cells, h = 12 mm) and 75x40x5 (15000 cells, h = 4 mm) of the collapse scene
(closed box, periodic z; ``ddt_alpha=False`` and the other settings of the coupler's engine),
dt = 9.85e-6 s, nu = 1e-6 m^2/s, rho = 1000 kg/m^3. Coupled-like fields: a packed column
(alpha in [0.4, 1], Ksl up to 1e5 kg m^-3 s^-1, Us ~ 0.1 m/s) that drifts a little every step,
as alpha, Ksl and Us do between coupling steps. Prints ms/step (median over repeats).

    .venv/bin/python benchmarks/bench_fluid_step.py [--steps 200] [--ref OTHER_fluid.py]

``--ref`` loads another version of fluid.py (e.g. ``git show HEAD:cfdem_collapse/coupler/fluid.py
> /tmp/fluid_ref.py``), times it on the same input and prints the largest differences of U and p.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse
import importlib.util
import statistics
import sys
import time

import numpy as np

from cfdem_collapse.coupler import fluid as fluid_mod

MESHES = [(25, 14, 5), (75, 40, 5)]
DT, NU, RHO, L = 9.85e-6, 1e-6, 1000.0, 0.3


def load(path: str):
    spec = importlib.util.spec_from_file_location("fluid_ref", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["fluid_ref"] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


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


def run(mod, shape, n_steps: int):
    h, steps = inputs(shape, n_steps)
    solver = mod.FluidSolver(shape, h, NU, RHO, DT, mod.Boundaries.scene_box(), ddt_alpha=False)
    times = []
    for a, a0, k, us in steps:
        t0 = time.perf_counter()
        rep = solver.step(a, a0, k, us)
        times.append(time.perf_counter() - t0)
    return solver, rep, times


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--ref", help="another fluid.py to time and compare against")
    args = ap.parse_args()
    mods = [("current", fluid_mod)] + ([("ref", load(args.ref))] if args.ref else [])
    for shape in MESHES:
        res = {}
        for name, mod in mods:
            solver, rep, times = run(mod, shape, args.steps)
            warm = times[5:]
            res[name] = solver
            print(
                f"{name:8s} {shape[0]}x{shape[1]}x{shape[2]} ({np.prod(shape)} cells): "
                f"median {statistics.median(warm) * 1e3:.2f} ms/step, mean {statistics.mean(warm) * 1e3:.2f}, "
                f"first {times[0] * 1e3:.1f} ms; p it {rep.pressure_iterations}, U it {rep.momentum_iterations}, "
                f"continuity {rep.continuity_error:.2e}, CFL {rep.max_cfl:.2e}",
                flush=True,
            )
        if "ref" in res:
            a, b = res["current"], res["ref"]
            du = max(np.abs(a.uf[c] - b.uf[c]).max() for c in range(3))
            umax = max(np.abs(b.uf[c]).max() for c in range(3))
            dp = np.abs(a.p - b.p).max()
            print(
                f"    after {args.steps} steps: max|dU| {du:.2e} (max|U| {umax:.2e}), "
                f"max|dp| {dp:.2e} (max|p| {np.abs(b.p).max():.2e})"
            )


if __name__ == "__main__":
    main()
