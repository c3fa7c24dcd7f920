"""Cost of one exchange (`coupler.exchange.Exchange.compute`: marker cells, voidfraction, Di Felice drag, cell
sums) per coupling step, against the numpy reference models it re-implements (`coupler.models`: divided,
voidfraction, difelice_coefficient, cell_sum, cell_average) on the same grains, in the same run.

The grains: N_GRAINS (J19's IM column at h_i = 30 d_p holds ~9 400) spread over the left third of the paper's IM
mesh (75 x 40 x 5 cells of h = 4 mm), of diameter d / h = 0.33 (that column's) and 1.0 (a grain as large as a
cell), some outside the mesh in x. Prints the CPU time per call (median over REPEATS, this process: the machine
may be shared) of both, their ratio, and whether the compiled exchange gives the reference's voidfraction and
K_i (to the reference test's tolerances).

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_exchange.py
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from cfdem_collapse.coupler import models  # noqa: E402
from cfdem_collapse.coupler.dem_library import AtomViews  # noqa: E402
from cfdem_collapse.coupler.exchange import Exchange  # noqa: E402
from cfdem_collapse.coupler.models import BoxMesh  # noqa: E402
from cfdem_collapse.coupler.settings import CouplingSettings  # noqa: E402

MESH = BoxMesh(75, 40, 5, 4e-3)
N_GRAINS, REPEATS = 9400, 100
RHO_F, NU, ALPHA_MIN = 1000.0, 1e-6, 0.3


def reference(atoms: AtomViews, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(eps, K_i, K_sl) by the numpy models."""
    cells = models.divided(atoms.x, atoms.radius, MESH)
    eps = models.voidfraction(cells, atoms.radius, MESH, ALPHA_MIN)
    centre = np.where(cells.centre >= 0, cells.centre, 0)
    k = models.difelice_coefficient(2 * atoms.radius, eps[centre], u[centre] - atoms.v, RHO_F, NU)
    k = np.where(cells.centre >= 0, k, 0.0)
    models.cell_average(cells, atoms.v, k, MESH)
    return eps, k, models.cell_sum(cells, k, MESH) / MESH.cell_volume


def cpu_per_call(call, repeats: int = REPEATS) -> float:
    times = []
    for _ in range(repeats):
        start = time.process_time()
        call()
        times.append(time.process_time() - start)
    return statistics.median(times)


def main() -> None:
    rng = np.random.default_rng(0)
    settings = CouplingSettings(rho_f=RHO_F, nu=NU, dt=1e-5, alpha_min=ALPHA_MIN)
    u, grad_p, div_tau = (rng.normal(0, s, (MESH.n_cells, 3)) for s in (0.01, 10.0, 1.0))
    for d_over_h in (0.33, 1.0):
        d = d_over_h * MESH.h
        x = rng.uniform([-0.5 * d, d, 0.0], [0.1, 0.06, 0.02], (N_GRAINS, 3))
        radius = 0.5 * d * (1 + 0.1 * rng.standard_normal(N_GRAINS))
        atoms = AtomViews(
            x,
            rng.normal(0, 0.05, (N_GRAINS, 3)),
            radius,
            *(np.zeros(s) for s in ((N_GRAINS, 3), N_GRAINS, (N_GRAINS, 3))),
        )
        exchange = Exchange(MESH, settings)
        compiled = cpu_per_call(lambda: exchange.compute(atoms, u, grad_p, div_tau))  # noqa: B023
        numpy_models = cpu_per_call(lambda: reference(atoms, u), max(5, REPEATS // 10))  # noqa: B023
        eps, k, ksl = reference(atoms, u)
        agree = (
            np.allclose(exchange.eps, eps, rtol=0, atol=1e-14)
            and np.allclose(atoms.ksl, k, rtol=1e-13, atol=0)
            and np.allclose(exchange.ksl, ksl, rtol=1e-13, atol=0)
        )
        print(
            f"{N_GRAINS} grains, d / h = {d_over_h}: exchange {compiled * 1e3:.2f} ms CPU per call, numpy models "
            f"{numpy_models * 1e3:.1f} ms ({numpy_models / compiled:.1f}x); same eps, K_i and K_sl: {agree}"
        )


if __name__ == "__main__":
    main()
