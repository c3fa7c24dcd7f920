"""Compile the built-in coupler's numba kernels into numba's on-disk cache; `make setup` runs it.

numba compiles a kernel at its first call, for the argument types of that call, and with
``cache=True`` keeps the machine code in the ``__pycache__`` next to its module, where every later
process finds it. Without this step a fresh checkout's first coupled run spends about a minute
compiling. One exchange of no atoms (`exchange.Exchange` runs one when it is built) and one fluid
step with a packed bed's voidfraction and drag on a small box of the collapse scene's boundaries
call every kernel a run calls, with the argument types of a run's calls (C-contiguous float64
arrays, as LIGGGHTS' per-atom views are).

    python -m cfdem_collapse.coupler.precompile
"""

from __future__ import annotations

import time

import numpy as np

from cfdem_collapse.coupler.exchange import Exchange
from cfdem_collapse.coupler.fluid import FluidSolver
from cfdem_collapse.coupler.models import BoxMesh
from cfdem_collapse.coupler.settings import CouplingSettings

__all__ = ["compile_kernels", "main"]

#: The box: enough cells for two multigrid levels and a non-trivial pressure solve.
SHAPE = (12, 12, 2)
CELL = 0.01  #: m
DT, NU, RHO = 1e-5, 1e-6, 1000.0  #: s, m^2/s, kg/m^3


def compile_kernels() -> float:
    """Call every kernel of the coupler once (compiling or loading each); returns the wall time [s]."""
    start = time.perf_counter()
    settings = CouplingSettings(rho_f=RHO, nu=NU, dt=DT, alpha_min=0.3)
    Exchange(BoxMesh(*SHAPE, CELL), settings)
    fluid = FluidSolver.from_settings(SHAPE, CELL, settings)
    alpha = np.ones(SHAPE)
    alpha[: SHAPE[0] // 2, : SHAPE[1] // 2] = 0.45  # a packed column in one corner
    us = np.zeros((*SHAPE, 3))
    us[..., 1] = -0.01 * (alpha < 1)
    fluid.step(alpha=alpha, alpha_old=alpha, ksl=1e5 * (1 - alpha), us=us)
    fluid.u  # noqa: B018 (cell_fields.cell_velocity, which the exchange reads every coupling step)
    fluid.grad_p()
    fluid.div_tau()
    return time.perf_counter() - start


def main() -> None:
    """`python -m cfdem_collapse.coupler.precompile`: `compile_kernels`, and say how long it took."""
    print(f"built-in coupler's kernels compiled or loaded from numba's cache in {compile_kernels():.1f} s")


if __name__ == "__main__":
    main()
