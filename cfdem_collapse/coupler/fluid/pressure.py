"""The pressure equation -div(eps_f^2 rA_f grad p) = rhs: CG preconditioned by a geometric V-cycle.

The operator is the 7-point `kernels.Stencil` of `kernels.pressure_stencil` (cfdemSolverPiso/
pEqn.H, model A). Its coefficient eps_f^2 rA_f changes every step (the voidfraction and Ksl do),
so the multigrid hierarchy is rebuilt each step; on a regular box that costs less than one
V-cycle:

* coarsening: cells are paired along every axis of at least 3 cells (i -> i // 2; an odd axis
  ends in a single-cell aggregate), down to at most `MAX_COARSE_CELLS` cells;
* coarse operator: rediscretisation, the conductance of a coarse face being the sum of the fine
  conductances it covers times h / (distance of the coarse centres) (cell-centred multigrid,
  Wesseling 1992, "An Introduction to Multigrid Methods", ch. 5; Galerkin with piecewise-constant
  transfers would over-weight it 2x); the diagonal parts that no face carries (fixed-pressure
  boundary faces, the reference cell) are summed over the aggregate;
* transfers: restriction = sum over the aggregate, prolongation = injection (its transpose);
* smoothing: `PRE_SWEEPS` forward Gauss-Seidel sweeps going down, as many backward going up, so
  the V-cycle is a symmetric positive definite preconditioner; the coarsest level is solved by
  its dense Cholesky factor (LAPACK's potrf through numba; a third of the cost of its inverse).

Written by hand: pyamg's smoothed aggregation needs a setup (~10x a V-cycle here) each time the
matrix changes, and no library offers a matrix-free geometric multigrid for numba.

CG (`pcg`) is scipy.sparse.linalg.cg's iteration with OpenFOAM's stopping rule (controls.py): the
normalised residual sum |r| / normFactor below `tolerance`, or below `rel_tol` x its initial value.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from .controls import Convergence
from .kernels import (
    Stencil,
    _across_rows,
    _along_row_at,
    _row_neighbour_sums,
    neighbour_table,
    residual_and_norm_factor,
)

__all__ = ["Hierarchy", "MAX_COARSE_CELLS", "PRE_SWEEPS", "PressureSolver", "finest", "new_hierarchy", "pcg", "rebuild"]

#: The coarsest level is solved directly once it has at most this many cells.
MAX_COARSE_CELLS = 128
#: Gauss-Seidel sweeps before (forward) and after (backward) each coarse-grid correction.
PRE_SWEEPS = 2


class Hierarchy(NamedTuple):
    """Levels of the V-cycle, all levels' arrays concatenated (level l is cells offsets[l]:offsets[l+1])."""

    shapes: np.ndarray  #: (levels, 3) cells per axis
    offsets: np.ndarray  #: (levels + 1,) cell offsets
    coarsened: np.ndarray  #: (levels, 3) bool, axis paired from level l to l + 1
    periodic: np.ndarray  #: (3,) bool
    diag: np.ndarray  #: stencil diagonals
    lower: np.ndarray  #: stencil lower coefficients, 3 per cell (level l at 3 offsets[l])
    upper: np.ndarray  #: stencil upper coefficients
    inverse_diag: np.ndarray  #: 1 / diag, per cell of every level (the smoother multiplies by it)
    #: lower / diag and upper / diag of the last axis, per cell of every level: the smoother's recurrence along a row
    lower_ratio: np.ndarray
    upper_ratio: np.ndarray
    #: (2, m, m) the coarsest level's Cholesky factor L (lower) and its transpose (L L^T = its dense matrix)
    coarsest_factor: np.ndarray
    neighbours: np.ndarray  #: (levels, 3, 2, max n) `kernels.neighbour_table` per level
    coarse_index: np.ndarray  #: (levels, 3, max n) the coarse cell of each cell along each axis
    x: np.ndarray  #: work: corrections per level
    b: np.ndarray  #: work: right-hand sides per level


def new_hierarchy(shape: tuple[int, int, int], periodic: np.ndarray) -> Hierarchy:
    """The levels of a box of `shape` cells (coefficients are set by `rebuild`)."""
    shapes, flags = [np.array(shape, dtype=np.int64)], []
    while int(np.prod(shapes[-1])) > MAX_COARSE_CELLS:
        n = shapes[-1]
        pair = n >= 3
        if not pair.any():
            break
        flags.append(pair)
        shapes.append(np.where(pair, (n + 1) // 2, n))
    flags.append(np.zeros(3, dtype=bool))
    offsets = np.concatenate([[0], np.cumsum([int(np.prod(s)) for s in shapes])]).astype(np.int64)
    total = int(offsets[-1])
    m = int(np.prod(shapes[-1]))
    return Hierarchy(
        np.array(shapes),
        offsets,
        np.array(flags),
        periodic.copy(),
        np.zeros(total),
        np.zeros(3 * total),
        np.zeros(3 * total),
        np.zeros(total),
        np.zeros(total),
        np.zeros(total),
        np.zeros((2, m, m)),
        np.array([_padded_table(s, periodic, int(shapes[0].max())) for s in shapes]),
        np.array([[np.arange(int(shapes[0].max())) // (2 if f else 1) for f in pair] for pair in flags]),
        np.zeros(total),
        np.zeros(total),
    )


def _padded_table(shape: np.ndarray, periodic: np.ndarray, n: int) -> np.ndarray:
    table = neighbour_table(shape, periodic)
    out = np.zeros((3, 2, n), dtype=np.int64)
    out[..., : table.shape[2]] = table
    return out


def finest(H: Hierarchy) -> Stencil:
    """The finest level's stencil, as views into the hierarchy (`kernels.pressure_stencil` fills it)."""
    return _level(H, 0)


@numba.njit(cache=True)
def _level(H, lev):
    o0, o1 = H.offsets[lev], H.offsets[lev + 1]
    shape = (H.shapes[lev, 0], H.shapes[lev, 1], H.shapes[lev, 2])
    shape4 = (3, shape[0], shape[1], shape[2])
    return Stencil(
        H.diag[o0:o1].reshape(shape),
        H.lower[3 * o0 : 3 * o1].reshape(shape4),
        H.upper[3 * o0 : 3 * o1].reshape(shape4),
        H.periodic,
        H.neighbours[lev],
    )


@numba.njit(cache=True)
def _vector(H, v, lev):
    o0, o1 = H.offsets[lev], H.offsets[lev + 1]
    return v[o0:o1].reshape((H.shapes[lev, 0], H.shapes[lev, 1], H.shapes[lev, 2]))


@numba.njit(cache=True)
def _width(coarse_i, n_fine, paired):
    """Fine cells in coarse cell coarse_i along an axis of n_fine cells."""
    return min(2, n_fine - 2 * coarse_i) if paired else 1


@numba.njit(cache=True)
def _face_weights(n_fine, n_coarse, paired, periodic):
    """Per fine cell along an axis, how its lower and upper coefficients enter its coarse cell's: (on, width) each.

    A fine cell's lower (upper) coefficient is its coarse cell's lower (upper) face when it is the first
    (last) cell of its aggregate (on = 1, else 0); a paired axis divides it by the distance of the coarse
    centres in fine cells, ``width`` (1 where the axis is not paired).
    """
    on_lo, on_hi, width_lo, width_hi = np.zeros(n_fine), np.zeros(n_fine), np.ones(n_fine), np.ones(n_fine)
    for i in range(n_fine):
        coarse_i = i // 2 if paired else i
        if i == (2 * coarse_i if paired else coarse_i):
            on_lo[i] = 1.0
            if paired and (periodic or coarse_i > 0):  # else no face below: the coefficient is 0
                below = (coarse_i - 1) % n_coarse if periodic else coarse_i - 1
                width_lo[i] = 0.5 * (_width(coarse_i, n_fine, paired) + _width(below, n_fine, paired))
        if i == (min(2 * coarse_i + 1, n_fine - 1) if paired else coarse_i):
            on_hi[i] = 1.0
            if paired and (periodic or coarse_i < n_coarse - 1):
                above = (coarse_i + 1) % n_coarse if periodic else coarse_i + 1
                width_hi[i] = 0.5 * (_width(coarse_i, n_fine, paired) + _width(above, n_fine, paired))
    return on_lo, on_hi, width_lo, width_hi


@numba.njit(cache=True)
def _coarsen(fine, coarse, flags, coarse_index, periodic):
    """Rediscretised coarse stencil of `fine` (see the module docstring); coarse_index: (3, max n) the coarse
    cell of each fine cell along each axis. The aggregates' faces come from `_face_weights`' tables: no branch
    per cell."""
    nf = fine.diag.shape
    nc = coarse.diag.shape
    coarse.diag[:] = 0.0
    coarse.lower[:] = 0.0
    coarse.upper[:] = 0.0
    w0 = _face_weights(nf[0], nc[0], flags[0], periodic[0])
    w1 = _face_weights(nf[1], nc[1], flags[1], periodic[1])
    w2 = _face_weights(nf[2], nc[2], flags[2], periodic[2])
    c0, c1, c2 = coarse_index[0], coarse_index[1], coarse_index[2]
    lo_f, up_f, lo_c, up_c = fine.lower, fine.upper, coarse.lower, coarse.upper
    for i0 in range(nf[0]):
        q0 = c0[i0]
        for i1 in range(nf[1]):
            q1 = c1[i1]
            for i2 in range(nf[2]):
                q2 = c2[i2]
                l0, u0 = lo_f[0, i0, i1, i2], up_f[0, i0, i1, i2]
                l1, u1 = lo_f[1, i0, i1, i2], up_f[1, i0, i1, i2]
                l2, u2 = lo_f[2, i0, i1, i2], up_f[2, i0, i1, i2]
                coarse.diag[q0, q1, q2] += fine.diag[i0, i1, i2] + (l0 + u0) + (l1 + u1) + (l2 + u2)
                lo_c[0, q0, q1, q2] += l0 / w0[2][i0] * w0[0][i0]
                up_c[0, q0, q1, q2] += u0 / w0[3][i0] * w0[1][i0]
                lo_c[1, q0, q1, q2] += l1 / w1[2][i1] * w1[0][i1]
                up_c[1, q0, q1, q2] += u1 / w1[3][i1] * w1[1][i1]
                lo_c[2, q0, q1, q2] += l2 / w2[2][i2] * w2[0][i2]
                up_c[2, q0, q1, q2] += u2 / w2[3][i2] * w2[1][i2]
    for i0 in range(nc[0]):
        for i1 in range(nc[1]):
            for i2 in range(nc[2]):
                Q = (i0, i1, i2)
                for d in range(3):
                    coarse.diag[Q] -= coarse.lower[d][Q] + coarse.upper[d][Q]


@numba.njit(cache=True)
def _dense(S):
    """The stencil as a dense matrix (C order of the cells)."""
    n0, n1, n2 = S.diag.shape
    m = n0 * n1 * n2
    A = np.zeros((m, m))
    for i0 in range(n0):
        for i1 in range(n1):
            for i2 in range(n2):
                P = (i0, i1, i2)
                row = (i0 * n1 + i1) * n2 + i2
                A[row, row] += S.diag[P]
                for d in range(3):
                    n = S.diag.shape[d]
                    for side, coef in ((-1, S.lower[d][P]), (1, S.upper[d][P])):
                        if coef == 0.0:
                            continue
                        j = P[d] + side
                        if S.periodic[d]:
                            j %= n
                        Q = (j, P[1], P[2]) if d == 0 else ((P[0], j, P[2]) if d == 1 else (P[0], P[1], j))
                        A[row, (Q[0] * n1 + Q[1]) * n2 + Q[2]] += coef
    return A


@numba.njit(cache=True)
def rebuild(H):
    """Coarse levels, the smoother's ratios and the coarsest level's Cholesky factor from the finest stencil (in H)."""
    nlev = len(H.shapes)
    for lev in range(nlev - 1):
        _coarsen(_level(H, lev), _level(H, lev + 1), H.coarsened[lev], H.coarse_index[lev], H.periodic)
    H.inverse_diag[:] = 1.0 / H.diag
    for lev in range(nlev):
        S, inverse = _level(H, lev), _vector(H, H.inverse_diag, lev)
        np.multiply(S.lower[2], inverse, _vector(H, H.lower_ratio, lev))
        np.multiply(S.upper[2], inverse, _vector(H, H.upper_ratio, lev))
    factor = np.linalg.cholesky(_dense(_level(H, nlev - 1)))  # symmetric positive definite (module docstring)
    H.coarsest_factor[0] = factor
    H.coarsest_factor[1] = factor.T


@numba.njit(cache=True, inline="always")
def _gauss_seidel_at(S, inverse_diag, b, x, P, km, kp, row):
    """The Gauss-Seidel update of cell P = (i0, i1, k) from the row's axis-0/1 sums and its neighbours km, kp."""
    i0, i1, k = P
    x[i0, i1, k] = (b[i0, i1, k] - _along_row_at(S, x, i0, i1, k, km, kp, row[k])) * inverse_diag[i0, i1, k]


@numba.njit(cache=True)
def _gauss_seidel(S, inverse_diag, lower_ratio, upper_ratio, b, x, forward, row):
    """One lexicographic Gauss-Seidel sweep on S x = b (forward, or backward: its adjoint).

    Per row (i0, i1) the terms of the rows around it first (`kernels._across_rows`: those rows are not
    changed by this one's update). Along the row, x_k = (b_k - s_k - l_k x_(k-1) - u_k x_(k+1)) / a_k with
    s_k the terms across rows: going forward x_(k+1) is still the old value, so
    c_k = (b_k - s_k - u_k x_(k+1)) / a_k is one vectorised pass and the sweep is the recurrence
    x_k = c_k - (l_k / a_k) x_(k-1) (backward: c_k with l_k x_(k-1), x_k = c_k - (u_k / a_k) x_(k+1)): the same
    sweep as point by point (to rounding), one multiply-subtract per cell on the chain instead of four
    operations. The row's two ends take their (wrapped) neighbours point by point, the first before the
    recurrence and the last after it. lower_ratio, upper_ratio: l / a and u / a of the last axis (`rebuild`).
    ``row``: work array of the row's length.
    """
    n0, n1, n2 = x.shape
    t = S.neighbours
    last = n2 - 1
    lo, up = S.lower[2], S.upper[2]
    for t0 in range(n0):
        i0 = t0 if forward else n0 - 1 - t0
        for t1 in range(n1):
            i1 = t1 if forward else n1 - 1 - t1
            _across_rows(S, x, i0, i1, row)
            first = 0 if forward else last  # the row's first cell in the sweep's order, then the inside, then its last
            _gauss_seidel_at(S, inverse_diag, b, x, (i0, i1, first), t[2, 0, first], t[2, 1, first], row)
            if forward:
                for k in range(1, last):
                    row[k] = (b[i0, i1, k] - row[k] - up[i0, i1, k] * x[i0, i1, k + 1]) * inverse_diag[i0, i1, k]
                for k in range(1, last):
                    x[i0, i1, k] = row[k] - lower_ratio[i0, i1, k] * x[i0, i1, k - 1]
            else:
                for k in range(1, last):
                    row[k] = (b[i0, i1, k] - row[k] - lo[i0, i1, k] * x[i0, i1, k - 1]) * inverse_diag[i0, i1, k]
                for k in range(last - 1, 0, -1):
                    x[i0, i1, k] = row[k] - upper_ratio[i0, i1, k] * x[i0, i1, k + 1]
            if last > 0:
                end = last - first
                _gauss_seidel_at(S, inverse_diag, b, x, (i0, i1, end), t[2, 0, end], t[2, 1, end], row)


@numba.njit(cache=True)
def _coarsest_solve(factor, b, x):
    """x = (L L^T)^-1 b by forward and back substitution, factor = (L, L^T)."""
    L, U = factor[0], factor[1]
    m = b.size
    for i in range(m):
        s = b[i]
        for j in range(i):
            s -= L[i, j] * x[j]
        x[i] = s / L[i, i]
    for i in range(m - 1, -1, -1):
        s = x[i]
        for j in range(i + 1, m):
            s -= U[i, j] * x[j]
        x[i] = s / U[i, i]


@numba.njit(cache=True, inline="always")
def _smoother(H, lev):
    """The smoother's arrays of level lev: 1 / diag, lower / diag and upper / diag of the last axis."""
    return _vector(H, H.inverse_diag, lev), _vector(H, H.lower_ratio, lev), _vector(H, H.upper_ratio, lev)


@numba.njit(cache=True)
def _vcycle(H, b, out):
    """out = V-cycle approximation of S^-1 b (b, out: finest-level arrays)."""
    nlev = len(H.shapes)
    row = np.empty(H.shapes[0, 2])  # the rows of every level are no longer than the finest's
    _vector(H, H.b, 0)[:] = b
    for lev in range(nlev - 1):
        S = _level(H, lev)
        x, bl = _vector(H, H.x, lev), _vector(H, H.b, lev)
        x[:] = 0.0
        inverse, lower_ratio, upper_ratio = _smoother(H, lev)
        for _ in range(PRE_SWEEPS):
            _gauss_seidel(S, inverse, lower_ratio, upper_ratio, bl, x, True, row)
        bc = _vector(H, H.b, lev + 1)
        bc[:] = 0.0
        c0, c1, c2 = H.coarse_index[lev, 0], H.coarse_index[lev, 1], H.coarse_index[lev, 2]
        n0, n1, n2 = x.shape
        for i0 in range(n0):
            for i1 in range(n1):
                _row_neighbour_sums(S, x, i0, i1, row)
                for i2 in range(n2):
                    res = bl[i0, i1, i2] - S.diag[i0, i1, i2] * x[i0, i1, i2] - row[i2]
                    bc[c0[i0], c1[i1], c2[i2]] += res
    o0, o1 = H.offsets[nlev - 1], H.offsets[nlev]
    _coarsest_solve(H.coarsest_factor, H.b[o0:o1], H.x[o0:o1])
    for lev in range(nlev - 2, -1, -1):
        S = _level(H, lev)
        x, bl, xc = _vector(H, H.x, lev), _vector(H, H.b, lev), _vector(H, H.x, lev + 1)
        c0, c1, c2 = H.coarse_index[lev, 0], H.coarse_index[lev, 1], H.coarse_index[lev, 2]
        n0, n1, n2 = x.shape
        for i0 in range(n0):
            for i1 in range(n1):
                for i2 in range(n2):
                    x[i0, i1, i2] += xc[c0[i0], c1[i1], c2[i2]]
        inverse, lower_ratio, upper_ratio = _smoother(H, lev)
        for _ in range(PRE_SWEEPS):
            _gauss_seidel(S, inverse, lower_ratio, upper_ratio, bl, x, False, row)
    out[:] = _vector(H, H.x, 0)


@numba.njit(cache=True)
def pcg(H, b, x, tolerance, rel_tol, maxiter, r, z, p, q):
    """Solve S x = b (S = H's finest stencil) from the initial x: CG with the V-cycle, OpenFOAM's stop.

    r, z, p, q: work arrays shaped as b. Returns (iterations, info): info 0 converged, 1 not.
    """
    S = _level(H, 0)
    if not np.any(b):
        x[:] = 0.0
        return 0, 0
    total, norm_factor = residual_and_norm_factor(S, b, x, r)
    limit = max(tolerance, rel_tol * total / norm_factor) * norm_factor
    n0, n1, n2 = b.shape
    row = np.empty(n2)
    rho_prev = 1.0
    for it in range(maxiter):
        if total < limit:
            return it, 0
        _vcycle(H, r, z)
        rho = 0.0
        for i0 in range(n0):
            for i1 in range(n1):
                for i2 in range(n2):
                    rho += r[i0, i1, i2] * z[i0, i1, i2]
        if it == 0:
            p[:] = z
        else:
            beta = rho / rho_prev
            for i0 in range(n0):
                for i1 in range(n1):
                    for i2 in range(n2):
                        p[i0, i1, i2] = z[i0, i1, i2] + beta * p[i0, i1, i2]
        pq = 0.0
        for i0 in range(n0):
            for i1 in range(n1):
                _row_neighbour_sums(S, p, i0, i1, row)
                for i2 in range(n2):
                    v = S.diag[i0, i1, i2] * p[i0, i1, i2] + row[i2]
                    q[i0, i1, i2] = v
                    pq += p[i0, i1, i2] * v
        a = rho / pq
        total = 0.0
        for i0 in range(n0):
            for i1 in range(n1):
                for i2 in range(n2):
                    x[i0, i1, i2] += a * p[i0, i1, i2]
                    r[i0, i1, i2] -= a * q[i0, i1, i2]
                    total += abs(r[i0, i1, i2])
        rho_prev = rho
    return maxiter, 1


class PressureSolver:
    """`pcg` with its hierarchy and work arrays allocated once for a box of `shape` cells."""

    def __init__(self, shape: tuple[int, int, int], periodic: np.ndarray) -> None:
        self.hierarchy = new_hierarchy(shape, periodic)
        self.stencil = finest(self.hierarchy)
        self.work = tuple(np.zeros(shape) for _ in range(4))  #: `pcg`'s work arrays

    def set_operator(self) -> None:
        """Rebuild the coarse levels after `self.stencil` changed."""
        rebuild(self.hierarchy)

    def solve(self, b: np.ndarray, x: np.ndarray, until: Convergence, maxiter: int = 1000) -> int:
        """Solve `self.stencil` x = b in place from the initial x; returns the CG iterations.

        Raises RuntimeError if CG does not converge in `maxiter` iterations.
        """
        it, info = pcg(self.hierarchy, b, x, until.tolerance, until.rel_tol, maxiter, *self.work)
        if info != 0:
            raise RuntimeError(f"pressure CG did not reach {until} in {maxiter} iterations")
        return int(it)
