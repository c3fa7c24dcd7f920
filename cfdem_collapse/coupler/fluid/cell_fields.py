"""The fluid's fields at the cell centres that the exchange reads, compiled: u, grad p and div(tau), once per
coupling step.

u is the mean of each cell's two faces; grad p is Gauss linear with cfdemSolverPiso's zeroGradient p on walls and
inlets and the fixed p of an outlet (the pressure gradient force, gradPForce.C); div(tau) is the viscous force's
field (viscForce.C). Each is a few passes along one axis at a time, the axis a compile-time constant, where NumPy
took shifted copies of every component along every axis. The same floating-point operations as the NumPy
expressions in the same order (tests/coupler/test_fluid_stages.py compares them with `PisoSolver`'s NumPy ones,
kept in tests/coupler/kernel_by_kernel_fluid.py, to the last bit).
"""

from __future__ import annotations

import numba
import numpy as np

from .kernels import INLET, OUTLET, WALL, _with

__all__ = ["cell_velocity", "div_tau", "pressure_gradient"]


@numba.njit(cache=True, inline="always")
def _ghost(inner, kind, wall_velocity):
    """The value beyond a box face: the wall's (or inlet's) velocity mirrored, else zero gradient (outlet)."""
    if kind == WALL or kind == INLET:
        return 2.0 * wall_velocity - inner
    return inner


@numba.njit(cache=True, inline="always")
def _cell_faces(x, P, d, n, periodic):
    """The cell field x on the two d-faces of cell P, linear (the mean of the face's two cells), the cell's own
    value on a non-periodic box face: (lower face, upper face)."""
    i = P[d]
    here = x[P]
    if periodic:
        below, above = x[_with(P, d, (i - 1) % n)], x[_with(P, d, (i + 1) % n)]
        return 0.5 * (here + below), 0.5 * (above + here)
    face_lo = 0.5 * (here + x[_with(P, d, i - 1)]) if i > 0 else here
    face_hi = 0.5 * (x[_with(P, d, i + 1)] + here) if i < n - 1 else here
    return face_lo, face_hi


@numba.njit(cache=True)
def _face_pairs(x, d, periodic, h, mean, divergence):
    """mean = 0.5 (x[P] + x[P + e_d]), the face-like x along d at the cells (the mean of each cell's two faces), and
    unless divergence is None (compiled without it) divergence += (x[P + e_d] - x[P]) / h."""
    numba.literally(d)
    n0, n1, n2 = mean.shape
    n = x.shape[d]
    for i0 in range(n0):
        for i1 in range(n1):
            for i2 in range(n2):
                P = (i0, i1, i2)
                up = (P[d] + 1) % n if periodic else P[d] + 1
                lo, hi = x[P], x[_with(P, d, up)]
                mean[P] = 0.5 * (lo + hi)
                if divergence is not None:
                    divergence[P] += (hi - lo) / h


@numba.njit(cache=True, nogil=True)
def cell_velocity(uf, periodic, out):
    """out[..., c] = the mean of component c's two faces of each cell (`grid.to_cells`); out: (n0, n1, n2, 3)."""
    _face_pairs(uf[0], 0, periodic[0], 1.0, out[..., 0], None)
    _face_pairs(uf[1], 1, periodic[1], 1.0, out[..., 1], None)
    _face_pairs(uf[2], 2, periodic[2], 1.0, out[..., 2], None)


@numba.njit(cache=True)
def _gradient_along(p, d, grid, out):
    """out = d p / d x_d at the cells: the difference of p on the cell's two d-faces over h, p on a face the mean
    of its two cells (`grid.to_faces`), the cell's own on a wall or inlet face (zeroGradient), the outlet's fixed
    p on an outlet face."""
    numba.literally(d)
    n0, n1, n2 = out.shape
    n = p.shape[d]
    periodic, h = grid.periodic[d], grid.h
    lo_outlet = not periodic and grid.kinds[d, 0] == OUTLET
    hi_outlet = not periodic and grid.kinds[d, 1] == OUTLET
    for i0 in range(n0):
        for i1 in range(n1):
            for i2 in range(n2):
                P = (i0, i1, i2)
                face_lo, face_hi = _cell_faces(p, P, d, n, periodic)
                if lo_outlet and P[d] == 0:
                    face_lo = grid.outlet_p[d, 0]
                if hi_outlet and P[d] == n - 1:
                    face_hi = grid.outlet_p[d, 1]
                out[P] = (face_hi - face_lo) / h


@numba.njit(cache=True, nogil=True)
def pressure_gradient(p, grid, out):
    """out[..., d] = Gauss-linear d p / d x_d of the kinematic pressure (`_gradient_along`); out: (n0, n1, n2, 3)."""
    _gradient_along(p, 0, grid, out[..., 0])
    _gradient_along(p, 1, grid, out[..., 1])
    _gradient_along(p, 2, grid, out[..., 2])


@numba.njit(cache=True)
def _add_second_difference(y, d, grid, c, h2, out):
    """out += (y_lo + y_hi - 2 y) / h^2 along d: component c's Laplacian term, Wall/Inlet values as Dirichlet data
    (the mirrored ghost) and zero gradient at an outlet."""
    numba.literally(d)
    n0, n1, n2 = out.shape
    n = y.shape[d]
    periodic = grid.periodic[d]
    kind_lo, kind_hi = grid.kinds[d, 0], grid.kinds[d, 1]
    wall_lo, wall_hi = grid.velocity[d, 0, c], grid.velocity[d, 1, c]
    for i0 in range(n0):
        for i1 in range(n1):
            for i2 in range(n2):
                P = (i0, i1, i2)
                i = P[d]
                here = y[P]
                if periodic:
                    lo, hi = y[_with(P, d, (i - 1) % n)], y[_with(P, d, (i + 1) % n)]
                else:
                    lo = y[_with(P, d, i - 1)] if i > 0 else _ghost(here, kind_lo, wall_lo)
                    hi = y[_with(P, d, i + 1)] if i < n - 1 else _ghost(here, kind_hi, wall_hi)
                out[P] += (lo + hi - 2.0 * here) / h2


@numba.njit(cache=True)
def _stress_component(lap, divu, d, grid, scale, out):
    """out = scale (lap + (2/3) d(div U)/dx_d): div U on the cell's two d-faces linear, the end value at a
    non-periodic box face."""
    numba.literally(d)
    n0, n1, n2 = out.shape
    n = divu.shape[d]
    periodic, h = grid.periodic[d], grid.h
    for i0 in range(n0):
        for i1 in range(n1):
            for i2 in range(n2):
                P = (i0, i1, i2)
                face_lo, face_hi = _cell_faces(divu, P, d, n, periodic)
                out[P] = scale * (lap[P] + (2.0 / 3.0) * ((face_hi - face_lo) / h))


@numba.njit(cache=True, nogil=True)
def div_tau(uf, grid, rho, nu, out):
    """out = div(tau), tau = rho nu [grad U + dev(T(grad U))]: rho nu [lap U + (2/3) grad(div U)] [N/m^3].

    U: the cell-centred velocity (the mean of each cell's two faces); lap U per component with Wall/Inlet values
    as Dirichlet data (ghost 2 U_wall - U) and zero gradient at an outlet; div U the MAC divergence of the faces;
    grad(div U) Gauss-linear (div U to the faces linearly, zero gradient at non-periodic ends). out: (n0, n1, n2, 3).
    """
    n0, n1, n2 = out.shape[0], out.shape[1], out.shape[2]
    per, h = grid.periodic, grid.h
    U, divu = np.empty((3, n0, n1, n2)), np.zeros((n0, n1, n2))
    _face_pairs(uf[0], 0, per[0], h, U[0], divu)
    _face_pairs(uf[1], 1, per[1], h, U[1], divu)
    _face_pairs(uf[2], 2, per[2], h, U[2], divu)
    lap = np.zeros((3, n0, n1, n2))
    h2 = h**2
    for c in range(3):
        _add_second_difference(U[c], 0, grid, c, h2, lap[c])
        _add_second_difference(U[c], 1, grid, c, h2, lap[c])
        _add_second_difference(U[c], 2, grid, c, h2, lap[c])
    scale = rho * nu
    _stress_component(lap[0], divu, 0, grid, scale, out[..., 0])
    _stress_component(lap[1], divu, 1, grid, scale, out[..., 1])
    _stress_component(lap[2], divu, 2, grid, scale, out[..., 2])
