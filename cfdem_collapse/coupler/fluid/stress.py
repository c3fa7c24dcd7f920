"""div(tau) of the fluid at the cell centres, compiled: the viscous force's field (viscForce.C), once per coupling step.

`piso.PisoSolver.div_tau` evaluates it here in one pass per term, where NumPy took shifted copies of every
component along every axis (a quarter of a fluid step's time at 1750 cells). The same floating-point
operations as the NumPy expression in the same order (tests/coupler/test_fluid_stages.py compares the two).
"""

from __future__ import annotations

import numba
import numpy as np

from .kernels import INLET, WALL, _with

__all__ = ["div_tau"]


@numba.njit(cache=True, inline="always")
def _ghost(inner, kind, wall_velocity):
    """The value beyond a box face: the wall's (or inlet's) velocity mirrored, else zero gradient (outlet)."""
    if kind == WALL or kind == INLET:
        return 2.0 * wall_velocity - inner
    return inner


@numba.njit(cache=True, nogil=True)
def div_tau(uf, grid, rho, nu, out):
    """out = div(tau), tau = rho nu [grad U + dev(T(grad U))]: rho nu [lap U + (2/3) grad(div U)] [N/m^3].

    U: the cell-centred velocity (the mean of each cell's two faces); lap U per component with Wall/Inlet values
    as Dirichlet data (ghost 2 U_wall - U) and zero gradient at an outlet; div U the MAC divergence of the faces;
    grad(div U) Gauss-linear (div U to the faces linearly, zero gradient at non-periodic ends). out: (n0, n1, n2, 3).
    """
    n0, n1, n2 = out.shape[0], out.shape[1], out.shape[2]
    cells = (n0, n1, n2)
    per, h = grid.periodic, grid.h
    U = np.empty((3, n0, n1, n2))
    divu = np.zeros((n0, n1, n2))
    for c in range(3):
        n = cells[c]
        for i0 in range(n0):
            for i1 in range(n1):
                for i2 in range(n2):
                    P = (i0, i1, i2)
                    up = (P[c] + 1) % n if per[c] else P[c] + 1
                    hi, lo = uf[c][_with(P, c, up)], uf[c][P]
                    U[c][P] = 0.5 * (lo + hi)
                    divu[P] += (hi - lo) / h
    h2 = h**2
    scale = rho * nu
    for i0 in range(n0):
        for i1 in range(n1):
            for i2 in range(n2):
                P = (i0, i1, i2)
                for c in range(3):
                    lap = 0.0
                    for d in range(3):
                        n, i = cells[d], P[d]
                        y = U[c][P]
                        if per[d]:
                            lo, hi = U[c][_with(P, d, (i - 1) % n)], U[c][_with(P, d, (i + 1) % n)]
                        else:
                            if i > 0:
                                lo = U[c][_with(P, d, i - 1)]
                            else:
                                lo = _ghost(y, grid.kinds[d, 0], grid.velocity[d, 0, c])
                            if i < n - 1:
                                hi = U[c][_with(P, d, i + 1)]
                            else:
                                hi = _ghost(y, grid.kinds[d, 1], grid.velocity[d, 1, c])
                        lap += (lo + hi - 2.0 * y) / h2
                    # grad(div U)_c: div U on the two c-faces of the cell, linear (the end value at a box face)
                    n, i = cells[c], P[c]
                    here = divu[P]
                    if per[c]:
                        below, above = divu[_with(P, c, (i - 1) % n)], divu[_with(P, c, (i + 1) % n)]
                        face_lo, face_hi = 0.5 * (here + below), 0.5 * (above + here)
                    else:
                        face_lo = 0.5 * (here + divu[_with(P, c, i - 1)]) if i > 0 else here
                        face_hi = 0.5 * (divu[_with(P, c, i + 1)] + here) if i < n - 1 else here
                    out[i0, i1, i2, c] = scale * (lap + (2.0 / 3.0) * ((face_hi - face_lo) / h))
