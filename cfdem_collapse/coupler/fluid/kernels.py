"""Compiled (numba) kernels of the PISO step: matrix-free stencils on the staggered grid.

Written by hand because no library assembles finite-volume stencils on a MAC grid in place: the
box is regular, so every operator of a step is a 7-point stencil whose coefficients are computed
where they are used, with no sparse matrix and no allocation.

Layout. Cell fields are (nx, ny, nz) arrays; component c of the velocity lives on its face grid
(`grid.face_shapes`): along a non-periodic axis c its index i is the face at x_c = i h between
cells i - 1 and i (i = 0 and n are the boundary faces); along a periodic axis face i lies between
cells i - 1 (mod n) and i. A `Stencil` holds, per unknown, the diagonal and the coefficients of
the lower and upper neighbour along each axis: row P reads
``diag[P] x[P] + sum_d (lower[d, P] x[P - e_d] + upper[d, P] x[P + e_d])`` (wrapped on periodic
axes; a coefficient with no neighbour is 0). Its rows are per unit volume, as OpenFOAM's fvMatrix
divided by the cell volume.

Momentum control volumes (CV) of component c: along d = c their faces are the cells between two
c-faces; along d != c they are the cell edges (c-face, d-face). `GridInfo.kinds` gives each box
face's `boundaries.FaceKind`.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
import scipy.sparse as sp

from .boundaries import FaceKind

__all__ = [
    "GridInfo",
    "NO_BOUNDARY",
    "Stencil",
    "add_direction",
    "apply_stencil",
    "as_csr",
    "cells_to_faces",
    "cells_to_cv_faces",
    "continuity_residual",
    "correct_velocity",
    "differences",
    "face_conductance",
    "jacobi",
    "neighbour_table",
    "new_stencil",
    "off_diagonal_solve",
    "outlet_zero_gradient",
    "pressure_rhs",
    "pressure_stencil",
    "residual",
    "residual_and_norm_factor",
    "subtract_pressure_gradient",
]

PERIODIC, WALL, INLET, OUTLET = int(FaceKind.PERIODIC), int(FaceKind.WALL), int(FaceKind.INLET), int(FaceKind.OUTLET)

#: Convection schemes (fvSchemes div(phi,U)): Gauss linear, Gauss upwind, Gauss limitedLinearV 1 (component-wise).
LINEAR, UPWIND, LIMITED_LINEAR = 0, 1, 2


class GridInfo(NamedTuple):
    """What the kernels need to know of the box: cell size, physics constants and boundaries."""

    h: float  #: cell edge [m]
    dt: float  #: time step [s]
    nu: float  #: kinematic viscosity [m^2/s]
    periodic: np.ndarray  #: (3,) bool
    kinds: np.ndarray  #: (3, 2) FaceKind per (axis, side)
    velocity: np.ndarray  #: (3, 2, 3) Wall/Inlet velocity per (axis, side)
    inlet_alpha: np.ndarray  #: (3, 2) voidfraction on inlet faces (1 elsewhere)
    outlet_p: np.ndarray  #: (3, 2) fixed kinematic pressure on outlet faces (0 elsewhere)


class Stencil(NamedTuple):
    """A 7-point operator on one grid (see the module docstring)."""

    diag: np.ndarray  #: (n0, n1, n2)
    lower: np.ndarray  #: (3, n0, n1, n2) coefficient of the neighbour at P - e_d
    upper: np.ndarray  #: (3, n0, n1, n2) coefficient of the neighbour at P + e_d
    periodic: np.ndarray  #: (3,) bool, the wrap of each axis
    neighbours: np.ndarray  #: `neighbour_table` of the grid


def new_stencil(shape: tuple[int, ...], periodic: np.ndarray) -> Stencil:
    """A zero `Stencil` on a grid of `shape`."""
    table = neighbour_table(np.array(shape, dtype=np.int64), periodic)
    return Stencil(np.zeros(shape), np.zeros((3, *shape)), np.zeros((3, *shape)), periodic.copy(), table)


# ---------------------------------------------------------------------------------------------- indexing
@numba.njit(cache=True, inline="always")
def _with(P, d, v):
    """The index tuple P with its component d replaced by v."""
    if d == 0:
        return (v, P[1], P[2])
    if d == 1:
        return (P[0], v, P[2])
    return (P[0], P[1], v)


@numba.njit(cache=True)
def _face_pairs(n, nf, periodic):
    """(lower, upper) cells along an axis of n cells whose mean gives each of its nf faces: wrapped
    if periodic, zero gradient (the end cell twice) at non-periodic ends."""
    lo, hi = np.empty(nf, np.int64), np.empty(nf, np.int64)
    for i in range(nf):
        if periodic:
            lo[i], hi[i] = (i - 1) % n, i % n
        else:
            lo[i], hi[i] = max(i - 1, 0), min(i, n - 1)
    return lo, hi


@numba.njit(cache=True)
def cells_to_faces(x, ax, periodic, out):
    """out = x interpolated to the faces normal to ax (linear; zero gradient at non-periodic ends).

    One loop nest per axis, the axis' face-to-cell pairs precomputed: no branch in the inner loops.
    """
    n0, n1, n2 = out.shape
    lo, hi = _face_pairs(x.shape[ax], out.shape[ax], periodic)
    if ax == 0:
        for i in range(n0):
            a, b = lo[i], hi[i]
            for j in range(n1):
                for k in range(n2):
                    out[i, j, k] = 0.5 * (x[a, j, k] + x[b, j, k])
    elif ax == 1:
        for i in range(n0):
            for j in range(n1):
                a, b = lo[j], hi[j]
                for k in range(n2):
                    out[i, j, k] = 0.5 * (x[i, a, k] + x[i, b, k])
    else:  # along the rows: the pairs (k - 1, k) between the ends without the table
        inside = min(x.shape[2], n2)
        for i in range(n0):
            for j in range(n1):
                out[i, j, 0] = 0.5 * (x[i, j, lo[0]] + x[i, j, hi[0]])
                for k in range(1, inside):
                    out[i, j, k] = 0.5 * (x[i, j, k - 1] + x[i, j, k])
                for k in range(inside, n2):
                    out[i, j, k] = 0.5 * (x[i, j, lo[k]] + x[i, j, hi[k]])


@numba.njit(cache=True)
def _difference_pairs(n, nout, periodic, to_cells):
    """(upper, lower) points along an axis of n whose difference gives each of the nout outputs (`differences`):
    to cells, the faces i + 1 and i; to faces, `_face_pairs` (the same point twice at a non-periodic end face,
    a difference of 0)."""
    if not to_cells:
        lo, up = _face_pairs(n, nout, periodic)
        return up, lo
    up, lo = np.empty(nout, np.int64), np.empty(nout, np.int64)
    for i in range(nout):
        up[i], lo[i] = (i + 1) % n if periodic else i + 1, i
    return up, lo


@numba.njit(cache=True)
def differences(x, ax, periodic, to_cells, out):
    """out = the differences of x along ax: face-like to cell-like (the right face minus the left,
    `grid.difference_to_cells`) if `to_cells`, else cell-like to face-like (the right cell minus the left, 0 on
    non-periodic end faces, `grid.difference_to_faces`)."""
    n0, n1, n2 = out.shape
    up, lo = _difference_pairs(x.shape[ax], out.shape[ax], periodic, to_cells)
    if ax == 0:
        for i in range(n0):
            a, b = up[i], lo[i]
            for j in range(n1):
                for k in range(n2):
                    out[i, j, k] = x[a, j, k] - x[b, j, k]
    elif ax == 1:
        for i in range(n0):
            for j in range(n1):
                a, b = up[j], lo[j]
                for k in range(n2):
                    out[i, j, k] = x[i, a, k] - x[i, b, k]
    else:
        for i in range(n0):
            for j in range(n1):
                for k in range(n2):
                    out[i, j, k] = x[i, j, up[k]] - x[i, j, lo[k]]


@numba.njit(cache=True)
def cells_to_cv_faces(cell, ax, periodic, out):
    """out[j] = cell[j - 1] along ax: a cell field on the CV faces of the component normal to ax (face j lies
    between that component's unknowns j - 1 and j; wrapped if periodic; the two end faces of a non-periodic axis
    are left as they are)."""
    n = cell.shape[ax]
    first, last = (0, n) if periodic else (1, n + 1)
    for j in range(first, last):
        source = (j - 1) % n
        if ax == 0:
            out[j, :, :] = cell[source, :, :]
        elif ax == 1:
            out[:, j, :] = cell[:, source, :]
        else:
            out[:, :, j] = cell[:, :, source]


# ---------------------------------------------------------------------------------------------- stencils
@numba.njit(cache=True)
def neighbour_table(shape, periodic):
    """(3, 2, max n) indices of the lower / upper neighbour along each axis: wrapped on a periodic axis,
    the cell itself at a non-periodic end (where a `Stencil`'s coefficient is 0)."""
    t = np.zeros((3, 2, max(shape[0], shape[1], shape[2])), np.int64)
    for d in range(3):
        n = shape[d]
        for i in range(n):
            t[d, 0, i] = (i - 1) % n if periodic[d] else max(i - 1, 0)
            t[d, 1, i] = (i + 1) % n if periodic[d] else min(i + 1, n - 1)
    return t


@numba.njit(cache=True, inline="always")
def _across_rows(S, x, i, j, out):
    """out[k] = the axis-0 and axis-1 terms of the neighbour sum (`_row_neighbour_sums`) at every k of row (i, j)."""
    t = S.neighbours
    lo, up = S.lower, S.upper
    im, ip, jm, jp = t[0, 0, i], t[0, 1, i], t[1, 0, j], t[1, 1, j]
    for k in range(x.shape[2]):
        out[k] = (
            lo[0, i, j, k] * x[im, j, k]
            + up[0, i, j, k] * x[ip, j, k]
            + lo[1, i, j, k] * x[i, jm, k]
            + up[1, i, j, k] * x[i, jp, k]
        )


@numba.njit(cache=True, inline="always")
def _along_row_at(S, x, i, j, k, km, kp, partial):
    """The neighbour sum at (i, j, k) from its axis-0/1 part `partial` and the row's neighbours km, kp."""
    return partial + S.lower[2, i, j, k] * x[i, j, km] + S.upper[2, i, j, k] * x[i, j, kp]


@numba.njit(cache=True, inline="always")
def _row_neighbour_sums(S, x, i, j, out):
    """out[k] = sum_d lower[d, P] x[P - e_d] + upper[d, P] x[P + e_d] at P = (i, j, k), for the whole row.

    Summed in the order d = 0, 1, 2, lower before upper; wrapped on periodic axes, the neighbour table's
    cell itself (its coefficient 0) at a non-periodic end. The kernels' innermost loop: the row's two
    ends take their neighbours from the table, the cells between them k -/+ 1, so that loop has no
    index table and vectorises.
    """
    _across_rows(S, x, i, j, out)
    t = S.neighbours
    last = x.shape[2] - 1
    out[0] = _along_row_at(S, x, i, j, 0, t[2, 0, 0], t[2, 1, 0], out[0])
    for k in range(1, last):
        out[k] = _along_row_at(S, x, i, j, k, k - 1, k + 1, out[k])
    if last > 0:
        out[last] = _along_row_at(S, x, i, j, last, t[2, 0, last], t[2, 1, last], out[last])


@numba.njit(cache=True)
def apply_stencil(S, x, out):
    """out = S x."""
    n0, n1, n2 = x.shape
    row = np.empty(n2)
    for i in range(n0):
        for j in range(n1):
            _row_neighbour_sums(S, x, i, j, row)
            for k in range(n2):
                out[i, j, k] = S.diag[i, j, k] * x[i, j, k] + row[k]


@numba.njit(cache=True)
def off_diagonal_solve(S, b, x, out):
    """out = (b - offdiag(S) x) / diag(S): HbyA of cfdemSolverPiso/pEqn.H (``UEqn.H()/UEqn.A()``)."""
    n0, n1, n2 = x.shape
    row = np.empty(n2)
    for i in range(n0):
        for j in range(n1):
            _row_neighbour_sums(S, x, i, j, row)
            for k in range(n2):
                out[i, j, k] = (b[i, j, k] - row[k]) / S.diag[i, j, k]


@numba.njit(cache=True, inline="always")
def _coefficient_sum(S, P):
    """Row sum of S at P: diag + the six neighbour coefficients (S applied to a constant field of 1)."""
    i, j, k = P
    lo, up = S.lower, S.upper
    return (
        S.diag[P] + lo[0, i, j, k] + up[0, i, j, k] + lo[1, i, j, k] + up[1, i, j, k] + lo[2, i, j, k] + up[2, i, j, k]
    )


@numba.njit(cache=True)
def residual_and_norm_factor(S, b, x, r):
    """r = b - S x; returns (sum |r|, OpenFOAM's normFactor) for the initial guess x (controls.py).

    normFactor = sum |S x - S xbar| + sum |b - S xbar| + 1e-20 with xbar = mean(x), S xbar = xbar x row sum.
    """
    n0, n1, n2 = x.shape
    xbar = np.mean(x)
    total = 0.0
    norm_factor = 1e-20
    row = np.empty(n2)
    for i in range(n0):
        for j in range(n1):
            _row_neighbour_sums(S, x, i, j, row)
            for k in range(n2):
                P = (i, j, k)
                ax = S.diag[P] * x[P] + row[k]
                a_xbar = xbar * _coefficient_sum(S, P)
                r[P] = b[P] - ax
                total += abs(r[P])
                norm_factor += abs(ax - a_xbar) + abs(b[P] - a_xbar)
    return total, norm_factor


@numba.njit(cache=True)
def residual(S, b, x, r):
    """r = b - S x; returns sum |r|."""
    n0, n1, n2 = x.shape
    total = 0.0
    row = np.empty(n2)
    for i in range(n0):
        for j in range(n1):
            _row_neighbour_sums(S, x, i, j, row)
            for k in range(n2):
                ri = b[i, j, k] - S.diag[i, j, k] * x[i, j, k] - row[k]
                r[i, j, k] = ri
                total += abs(ri)
    return total


@numba.njit(cache=True)
def jacobi(S, b, x, r, tolerance, rel_tol, max_sweeps):
    """Jacobi sweeps x += (b - S x) / diag until OpenFOAM's normalised residual converges (controls.py).

    Returns the number of sweeps, or -1 if the residual fell by less than 10x in one sweep (after
    the second) or `max_sweeps` were not enough (the caller then uses a Krylov solver).
    """
    n0, n1, n2 = x.shape
    total, norm_factor = residual_and_norm_factor(S, b, x, r)
    limit = max(tolerance, rel_tol * total / norm_factor) * norm_factor
    previous = np.inf
    for sweep in range(max_sweeps + 1):
        if sweep > 0:
            total = residual(S, b, x, r)
        if total < limit:
            return sweep
        if sweep == max_sweeps or (sweep >= 2 and total > 0.1 * previous):
            return -1
        previous = total
        for i in range(n0):
            for j in range(n1):
                for k in range(n2):
                    x[i, j, k] += r[i, j, k] / S.diag[i, j, k]
    return -1


# ---------------------------------------------------------------------------------------------- momentum
#: `add_direction`'s code for "no boundary face here" (the CV faces along a component's own axis).
NO_BOUNDARY = -1


@numba.njit(cache=True)
def _limited_linear(r):
    """OpenFOAM's limitedLinear(1) limiter psi(r) = max(min(2 r, 1), 0) (limitedLinear.H, k = 1)."""
    return min(max(2.0 * r, 0.0), 1.0)


@numba.njit(cache=True, inline="always")
def _at(d, j, a, b):
    """The index of point j along axis d of line (a, b), the line's other two axes in their order."""
    if d == 0:
        return (j, a, b)
    if d == 1:
        return (a, j, b)
    return (a, b, j)


@numba.njit(cache=True, inline="always")
def _extents(shape, d):
    """(points along d, the other two axes' extents in their order) of a 3-d shape."""
    if d == 0:
        return shape[0], shape[1], shape[2]
    if d == 1:
        return shape[1], shape[0], shape[2]
    return shape[2], shape[0], shape[1]


@numba.njit(cache=True)
def _limiter(Fj, j, delta, inner, periodic, nf, a, b):
    """F (U_f^limitedLinear - U_f^upwind) on face j of line (a, b): 0.5 psi(r) (U_down - U_up) F, r = upstream
    jump / jump (the jump across face j at delta[j + 1, a, b])."""
    up = j - 1 if Fj > 0 else j + 1
    if periodic:
        up = up % nf
    dj = delta[j + 1, a, b]
    ratio = delta[up + 1, a, b] / dj if abs(dj) > 1e-300 else 0.0
    sg = 1.0 if Fj > 0 else (-1.0 if Fj < 0 else 0.0)
    return inner[j] * Fj * (0.5 * _limited_linear(ratio) * sg * dj)


@numba.njit(cache=True)
def _assemble_row(d, i, a, b, jl, jr, face_lo, face_hi, T, diag, lower, upper, rhs, delta, inner, periodic, scheme, h):
    """Row i of line (a, b) of `add_direction` from its lower and upper CV faces, each (F, gamma, ghost, boundary)."""
    FL, GL, gL, bL = face_lo
    FR, GR, gR, bR = face_hi
    if scheme == LINEAR:  # U_f = mean of the two sides; the wall value on a boundary face
        wL = FL / h if bL == 0 else 0.5 * FL / h
        wR = FR / h if bR == 1 else 0.5 * FR / h
    else:  # U_f = the upstream value
        wL = FL / h if bL == 0 else max(FL, 0.0) / h
        wR = FR / h if bR == 1 else min(FR, 0.0) / h
    lo = -(GL + wL)
    hi = wR - GR
    diag[_at(d, i, a, b)] += GL + GR + wL - wR
    r = (T[_at(d, jr, a, b)] - T[_at(d, jl, a, b)]) / h
    if bL == 0:
        r -= lo * gL
    else:
        lower[_at(d, i, a, b)] = lo
    if bR == 1:
        r -= hi * gR
    else:
        upper[_at(d, i, a, b)] = hi
    if scheme == LIMITED_LINEAR:
        nf = delta.shape[0] - 2
        left = _limiter(FL, jl, delta, inner, periodic, nf, a, b)
        r += (left - _limiter(FR, jr, delta, inner, periodic, nf, a, b)) / h
    rhs[_at(d, i, a, b)] += r


@numba.njit(cache=True)
def _jumps(d, u, j, periodic, kind_lo, kind_hi, ghost_lo, ghost_hi, out):
    """out[a, b] = the jump of u across CV face j of every line (a, b): u_j - u_(j-1), wrapped if periodic; on a
    box face the wall/inlet value (ghost) or, at an outlet, zero gradient beyond; 0 on the end faces of d = c."""
    numba.literally(d)  # compiled per axis: its branches fold
    m, A, B = _extents(u.shape, d)
    if periodic or 0 < j < m:
        above, below = j % m, (j - 1) % m
        for a in range(A):
            for b in range(B):
                out[a, b] = u[_at(d, above, a, b)] - u[_at(d, below, a, b)]
    elif j == 0 and kind_lo != NO_BOUNDARY:
        for a in range(A):
            for b in range(B):
                out[a, b] = u[_at(d, 0, a, b)] if kind_lo == OUTLET else u[_at(d, 0, a, b)] - ghost_lo
    elif j == m and kind_hi != NO_BOUNDARY:
        for a in range(A):
            for b in range(B):
                out[a, b] = -u[_at(d, m - 1, a, b)] if kind_hi == OUTLET else ghost_hi - u[_at(d, m - 1, a, b)]


@numba.njit(cache=True)
def _add_direction(
    d, F, gamma, T, u, diag, lower, upper, rhs, periodic, first, last, kind_lo, kind_hi, ghost_lo, ghost_hi, scheme, h
):
    """`add_direction` along the axis d, compiled per axis (d a literal: its branches fold)."""
    numba.literally(d)
    m, A, B = _extents(u.shape, d)
    if periodic and m == 1:
        return  # a single cell across a periodic axis: no flux
    nf = F.shape[d]
    inner = np.zeros(nf)  # 1 where the limitedLinear correction applies
    for j in range(nf):
        inner[j] = 1.0 if periodic or first < j < last else 0.0
    # plane by plane along d, every loop over (a, b) innermost: contiguous in memory unless d is the last axis
    delta = np.zeros((nf + 2, A, B))  # jump across face j at delta[j + 1]; 0 beyond the ends (no upstream face)
    for j in range(nf):
        _jumps(d, u, j, periodic, kind_lo, kind_hi, ghost_lo, ghost_hi, delta[j + 1])
    lo_end, hi_end = (0, m) if periodic else (1, m - 1)  # rows whose two faces are both inner faces
    correction = np.zeros((nf, A, B))  # the limitedLinear correction of each inner face
    if scheme == LIMITED_LINEAR:  # `_limiter`, its two upstream planes chosen per face by value, not by index
        for j in range(lo_end, nf - lo_end):
            below, above = ((j - 1) % nf + 1, (j + 1) % nf + 1) if periodic else (j, j + 2)
            for a in range(A):
                for b in range(B):
                    Fj, dj = F[_at(d, j, a, b)], delta[j + 1, a, b]
                    upstream = delta[below, a, b] if Fj > 0 else delta[above, a, b]
                    ratio = upstream / dj if abs(dj) > 1e-300 else 0.0
                    sg = 1.0 if Fj > 0 else (-1.0 if Fj < 0 else 0.0)
                    correction[j, a, b] = inner[j] * Fj * (0.5 * _limited_linear(ratio) * sg * dj)
    for i in range(lo_end, hi_end):  # the same terms as `_assemble_row`, without its box faces
        jr = i + 1 - (m if periodic and i == m - 1 else 0)
        for a in range(A):
            for b in range(B):
                FL, FR = F[_at(d, i, a, b)], F[_at(d, jr, a, b)]
                if scheme == LINEAR:
                    wL, wR = 0.5 * FL / h, 0.5 * FR / h
                else:
                    wL, wR = max(FL, 0.0) / h, min(FR, 0.0) / h
                GL, GR = gamma[_at(d, i, a, b)], gamma[_at(d, jr, a, b)]
                diag[_at(d, i, a, b)] += GL + GR + wL - wR
                lower[_at(d, i, a, b)] = -(GL + wL)
                upper[_at(d, i, a, b)] = wR - GR
                r = (T[_at(d, jr, a, b)] - T[_at(d, i, a, b)]) / h
                r += (correction[i, a, b] - correction[jr, a, b]) / h
                rhs[_at(d, i, a, b)] += r
    if periodic or kind_lo == NO_BOUNDARY:
        return  # no box face along d; the rows 0 and m - 1 are then unknowns on box faces, set by the caller
    # the two rows next to a box face, each from its two faces' (F, gamma, ghost, which box face): a Wall/Inlet
    # face carries the wall value half a cell away (gamma doubled), an Outlet no flux and no diffusion
    outlet_lo, outlet_hi = kind_lo == OUTLET, kind_hi == OUTLET
    for a in range(A):
        for b in range(B):
            box = (0.0, 0.0, 0.0, 0) if outlet_lo else (F[_at(d, 0, a, b)], 2.0 * gamma[_at(d, 0, a, b)], ghost_lo, 0)
            inside = (F[_at(d, 1, a, b)], gamma[_at(d, 1, a, b)], 0.0, -1)
            _assemble_row(d, 0, a, b, 0, 1, box, inside, T, diag, lower, upper, rhs, delta, inner, periodic, scheme, h)
            box = (0.0, 0.0, 0.0, 1) if outlet_hi else (F[_at(d, m, a, b)], 2.0 * gamma[_at(d, m, a, b)], ghost_hi, 1)
            inside = (F[_at(d, m - 1, a, b)], gamma[_at(d, m - 1, a, b)], 0.0, -1)
            _assemble_row(
                d, m - 1, a, b, m - 1, m, inside, box, T, diag, lower, upper, rhs, delta, inner, periodic, scheme, h
            )


@numba.njit(cache=True)
def add_direction(
    F, gamma, T, u, diag, lower, upper, rhs, d, periodic, first, last, kind_lo, kind_hi, ghost_lo, ghost_hi, scheme, h
):
    """Add to the momentum rows of one component the terms of its CV faces along one axis d.

    All arrays are the component's own (C order; axis d is the direction): u, diag, lower, upper (the
    coefficients along d), rhs over the unknowns, m of them along d. F, gamma, T over the CV faces along d,
    face j lying between unknowns j - 1 and j (m + 1 along d; m and wrapped if `periodic`): F the superficial
    flux eps U of the old velocity [m/s], gamma = eps nu / h^2 [1/s], T the explicit stress flux [m/s^2]
    (`stages._cv_terms`). Real CV faces are first..last; on a box face (kind_lo / kind_hi a
    `FaceKind`, or NO_BOUNDARY) a Wall/Inlet gives u its value ghost_lo / ghost_hi half a cell
    away (gamma doubled), an Outlet zero gradient (no flux, no diffusion). With NO_BOUNDARY (d = c on a
    non-periodic axis) the rows 0 and m - 1 are left as they are: their unknowns lie on the box's faces, and
    the caller gives them rows of their own (`stages.momentum_predictor`'s identity rows).

    Per unit volume (cfdemSolverPiso/UEqn.H, model A): ``sum_f F_f (U_f - u)/h`` with U_f of
    `scheme` (LINEAR: the mean of both sides; UPWIND and LIMITED_LINEAR: the upstream value, the
    latter plus the explicit limitedLinear(1) correction ``F (U_f^LL - U_f^up)``), and
    ``sum_f gamma_f (u - U_nb)`` of ``-laplacian(voidfraction nuEff, U)``; ``(T_hi - T_lo)/h`` of
    ``div(voidfraction nuEff dev2(T(grad U)))`` to the right-hand side.

    One compilation of the assembly per axis, each with its d a constant: every array is indexed in its own C
    layout (views with d first would be strided, which numba cannot vectorise).
    """
    if d == 0:
        _add_direction(
            0, F, gamma, T, u, diag, lower, upper, rhs, periodic, first, last, kind_lo, kind_hi, ghost_lo, ghost_hi,
            scheme, h,
        )  # fmt: skip
    elif d == 1:
        _add_direction(
            1, F, gamma, T, u, diag, lower, upper, rhs, periodic, first, last, kind_lo, kind_hi, ghost_lo, ghost_hi,
            scheme, h,
        )  # fmt: skip
    else:
        _add_direction(
            2, F, gamma, T, u, diag, lower, upper, rhs, periodic, first, last, kind_lo, kind_hi, ghost_lo, ghost_hi,
            scheme, h,
        )  # fmt: skip


@numba.njit(cache=True)
def _gradient_tables(n, nf, periodic, kinds, outlet_p, outlets):
    """Per c-face i of an axis of n cells: g_i = (upper_w[i] p[upper[i]] - lower_w[i] p[lower[i]] + offset[i]) / h.

    Inner (and periodic) faces: (p_i - p_(i-1)) / h. Box faces: 0, or with `outlets` on an outlet
    face the gradient to its fixed p half a cell away.
    """
    lower, upper = np.zeros(nf, np.int64), np.zeros(nf, np.int64)
    lower_w, upper_w, offset = np.zeros(nf), np.zeros(nf), np.zeros(nf)
    for i in range(nf):
        if periodic or 0 < i < n:
            lower[i], upper[i] = (i - 1) % n, i % n
            lower_w[i] = upper_w[i] = 1.0
        elif outlets and kinds[0 if i == 0 else 1] == OUTLET:
            if i == 0:
                upper_w[i], offset[i] = 2.0, -2.0 * outlet_p[0]
            else:
                lower[i], lower_w[i], offset[i] = n - 1, 2.0, 2.0 * outlet_p[1]
    return lower, upper, lower_w, upper_w, offset


@numba.njit(cache=True, inline="always")
def _minus_gradient(base, coef, coef2, q, g):
    """base - coef (coef2) g at q (coef2 None: compiled without it)."""
    if coef2 is None:
        return base[q] - coef[q] * g
    return base[q] - coef[q] * coef2[q] * g


@numba.njit(cache=True)
def _subtract_gradient(c, base, coef, coef2, p, h, tables, out):
    """out = base - coef (coef2) g on the c-faces, g of `_gradient_tables`; one loop nest per axis."""
    lower, upper, wl, wu, offset = tables
    n0, n1, n2 = out.shape
    if c == 0:
        for i in range(n0):
            a, b, x, y, o = lower[i], upper[i], wl[i], wu[i], offset[i]
            for j in range(n1):
                for k in range(n2):
                    g = (y * p[b, j, k] - x * p[a, j, k] + o) / h
                    out[i, j, k] = _minus_gradient(base, coef, coef2, (i, j, k), g)
    elif c == 1:
        for i in range(n0):
            for j in range(n1):
                a, b, x, y, o = lower[j], upper[j], wl[j], wu[j], offset[j]
                for k in range(n2):
                    g = (y * p[i, b, k] - x * p[i, a, k] + o) / h
                    out[i, j, k] = _minus_gradient(base, coef, coef2, (i, j, k), g)
    else:
        for i in range(n0):
            for j in range(n1):
                for k in range(n2):
                    g = (wu[k] * p[i, j, upper[k]] - wl[k] * p[i, j, lower[k]] + offset[k]) / h
                    out[i, j, k] = _minus_gradient(base, coef, coef2, (i, j, k), g)


@numba.njit(cache=True)
def subtract_pressure_gradient(c, b, eps_c, p, h, periodic, out):
    """out = b - e_f grad p on the c-faces (predictor right-hand side; 0 gradient on boundary faces);
    e_f = eps_f for model A, 1 for model B (cfdemSolverPiso.C's UEqn)."""
    no_kinds, no_p = np.zeros(2, np.int64), np.zeros(2)
    tables = _gradient_tables(p.shape[c], out.shape[c], periodic[c], no_kinds, no_p, False)
    _subtract_gradient(c, b, eps_c, None, p, h, tables, out)


# ---------------------------------------------------------------------------------------------- pressure
@numba.njit(cache=True)
def face_conductance(c, eps_c, pressure_eps_c, diag_c, grid, out_rA, out_w):
    """rA = 1/A of the momentum matrix and w = eps_f e_f rA / h^2 on the c-faces (cfdemSolverPiso/pEqn.H:
    ``laplacian(rUAvoidfraction, p)``), e_f the voidfraction the pressure gradient carries in the momentum
    equation: e_f = eps_f for model A (eps_f^2 rA), 1 for model B (eps_f rA).

    Wall and inlet faces carry no pressure coupling (zeroGradient p: w = 0); an outlet face takes rA
    of the face next to it (zeroGradient HbyA) and twice the conductance (the fixed p is half a
    cell away).
    """
    h2 = grid.h * grid.h
    n = eps_c.shape[c]
    n0, n1, n2 = eps_c.shape
    for i0 in range(n0):
        for i1 in range(n1):
            for i2 in range(n2):
                P = (i0, i1, i2)
                i = P[c]
                out_rA[P] = 1.0 / diag_c[P]
                out_w[P] = eps_c[P] * pressure_eps_c[P] * out_rA[P] / h2
                if grid.periodic[c] or 0 < i < n - 1:
                    continue
                side = 0 if i == 0 else 1
                if grid.kinds[c, side] == OUTLET:
                    inner = _with(P, c, 1 if side == 0 else n - 2)
                    out_rA[P] = 1.0 / diag_c[inner]
                    out_w[P] = 2.0 * eps_c[P] * pressure_eps_c[P] * out_rA[P] / h2
                else:
                    out_w[P] = 0.0


@numba.njit(cache=True)
def outlet_zero_gradient(c, x, grid):
    """Outlet faces of component c take the value of the face next to them (zeroGradient)."""
    if grid.periodic[c]:
        return
    n = x.shape[c]
    for side in range(2):
        if grid.kinds[c, side] != OUTLET:
            continue
        i, inner = (0, 1) if side == 0 else (n - 1, n - 2)
        for j in range(x.shape[(c + 1) % 3]):
            for k in range(x.shape[(c + 2) % 3]):
                P = _with(_with((0, 0, 0), (c + 1) % 3, j), (c + 2) % 3, k)
                x[_with(P, c, i)] = x[_with(P, c, inner)]


@numba.njit(cache=True)
def pressure_stencil(w, periodic, reference_cell, S):
    """S = -div(w grad .) on the cells, per unit volume, from the face conductances w[c] [1/s / m^2 ...].

    Row i: sum_f w_f (p_i - p_nb); a boundary face with w > 0 (an outlet) couples to its fixed value,
    which the right-hand side carries. With `reference_cell` (no outlet: p is defined up to a
    constant) cell 0's diagonal is doubled, as OpenFOAM's ``pEqn.setReference(0, 0)`` adds its own
    diagonal to it.
    """
    n0, n1, n2 = S.diag.shape
    cells = (n0, n1, n2)
    for i0 in range(n0):
        for i1 in range(n1):
            for i2 in range(n2):
                P = (i0, i1, i2)
                diag = 0.0
                for d in range(3):
                    S.lower[d][P] = 0.0
                    S.upper[d][P] = 0.0
                    n = cells[d]
                    if periodic[d] and n == 1:
                        continue
                    i = P[d]
                    wl = w[d][P]
                    up = (i + 1) % n if periodic[d] else i + 1
                    wr = w[d][_with(P, d, up)]
                    diag += wl + wr
                    if periodic[d] or i > 0:
                        S.lower[d][P] = -wl
                    if periodic[d] or i < n - 1:
                        S.upper[d][P] = -wr
                S.diag[P] = diag
    if reference_cell:
        S.diag[0, 0, 0] *= 2.0


@numba.njit(cache=True)
def pressure_rhs(q, ddt_eps, w, grid, out):
    """out = -div(q) - d(eps)/dt + outlet terms: the right-hand side of pEqn for the flux q = eps_f HbyA.

    pEqn.H: ``laplacian(voidfractionf^2 rAUf, p) == fvc::div(voidfractionf phiHbyA) + fvc::ddt(voidfraction)``,
    here negated (the stencil is -laplacian). A fixed outlet pressure adds w_f p_out.
    """
    n0, n1, n2 = out.shape
    cells = (n0, n1, n2)
    h = grid.h
    for i0 in range(n0):
        for i1 in range(n1):
            for i2 in range(n2):
                P = (i0, i1, i2)
                s = -ddt_eps[P]
                for d in range(3):
                    n = cells[d]
                    i = P[d]
                    up = (i + 1) % n if grid.periodic[d] else i + 1
                    s += (q[d][P] - q[d][_with(P, d, up)]) / h
                    if not grid.periodic[d]:
                        if i == 0 and grid.kinds[d, 0] == OUTLET:
                            s += w[d][P] * grid.outlet_p[d, 0]
                        if i == n - 1 and grid.kinds[d, 1] == OUTLET:
                            s += w[d][_with(P, d, n)] * grid.outlet_p[d, 1]
                out[P] = s


@numba.njit(cache=True)
def correct_velocity(c, hbya, rA, eps_c, p, grid, out):
    """u = HbyA - rA e_f grad p on the c-faces (cfdemSolverPiso.C: ``U -= voidfraction rUA fvc::grad(p)``
    for model A, e_f = eps_f; ``U -= rUA fvc::grad(p)`` for model B, e_f = 1).

    No correction on wall/inlet faces; on an outlet face the gradient is taken to the fixed p half a
    cell away.
    """
    tables = _gradient_tables(p.shape[c], out.shape[c], grid.periodic[c], grid.kinds[c], grid.outlet_p[c], True)
    _subtract_gradient(c, hbya, rA, eps_c, p, grid.h, tables, out)


@numba.njit(cache=True)
def continuity_residual(q, ddt_eps, h, periodic, out):
    """out = d(eps)/dt + div(q) per cell, q = eps_f U the superficial face flux [1/s]."""
    n0, n1, n2 = out.shape
    cells = (n0, n1, n2)
    for i0 in range(n0):
        for i1 in range(n1):
            for i2 in range(n2):
                P = (i0, i1, i2)
                s = ddt_eps[P]
                for d in range(3):
                    n = cells[d]
                    up = (P[d] + 1) % n if periodic[d] else P[d] + 1
                    s += (q[d][_with(P, d, up)] - q[d][P]) / h
                out[P] = s


def as_csr(S: Stencil) -> sp.csr_matrix:
    """The stencil as a scipy CSR matrix over the C-ordered unknowns (for Krylov fall-backs and tests)."""
    shape = S.diag.shape
    index = np.arange(S.diag.size).reshape(shape)
    rows, cols, vals = [index.ravel()], [index.ravel()], [S.diag.ravel()]
    for d in range(3):
        for coef, shift in ((S.lower[d], 1), (S.upper[d], -1)):
            neighbour = np.roll(index, shift, axis=d)  # P - e_d (shift 1) or P + e_d (shift -1), wrapped
            keep = coef != 0.0
            rows.append(index[keep])
            cols.append(neighbour[keep])
            vals.append(coef[keep])
    n = S.diag.size
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
