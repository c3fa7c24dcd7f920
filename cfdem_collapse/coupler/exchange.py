"""The particle-fluid exchange of one coupling step: compiled, in place, on one rank's particles.

What is exchanged is cfdemSolverPiso's coupling with ``modelType A`` or ``B`` and the project's
couplingProperties (CFD/constant/couplingProperties.j2):

* voidfraction ``divided`` (dividedVoidFraction.C): 29 marker points per sphere (`models.DIVIDED_POINTS`),
  each carrying 1/29 of the particle volume V_i to its cell (points outside the mesh lumped into
  the centre cell, particles whose centre is outside carry nothing);
  ``eps_c = max(1 - sum_i w_ic V_i / V_c, alphaMin)``;
* per particle, with the fluid of t_k in its centre cell (``interpolation false``): the Di Felice
  coefficient K_i on the slip u_f - v_i (DiFeliceDrag.C, J19 eqs. C.10-C.12), handed to LIGGGHTS as
  ``Ksl`` and ``uf`` of ``couple/cfd/force/implicit`` (fix_cfd_coupling_force_implicit.cpp, which
  applies K_i (u_f - v) with the current v at every DEM step), and the explicit ``dragforce``
  ``V_i (-rho_f grad p + div tau) - rho_f V_i g`` (gradPForce.C, viscForce.C, Archimedes.C); under
  model B the drag coefficient is K_i / eps (DiFeliceDrag.C; J19 eq. C.10's alpha_f^(1 - chi)) and the
  grains get no gradP or viscous force (CFDEM refuses both with B), only Archimedes' (which a scene can
  leave out: ``buoyancy`` False, the scene's fluid.archimedes);
* cell sums for the fluid's implicit source (implicitCouple.C): ``K_sl = sum_i w_ic K_i / V_c`` and
  the K-weighted particle velocity ``Us_K = sum_i w_ic K_i v_i / sum_i w_ic K_i`` (0 in empty cells);
  and the grains' volume flux ``j_s = sum_i w_ic V_i v_i / V_c`` (alpha_s Us of dense.C's volume
  average), whose divergence is d(alpha_f)/dt of ``useDDTvoidfraction a``.

The kernels read LIGGGHTS' own per-atom arrays (`dem_library.AtomViews`, no copies) and write
``Ksl``, ``uf``, ``dragforce`` in place. The sums are those of `models.divided` + `models.voidfraction`
+ `models.cell_sum` / `models.cell_average` (particle by particle; a particle's marker points that
share a cell are added as one term, count x weight, so the round-off differs from the per-point sum). One
compiled pass finds each particle's distinct cells and their point counts (`marker_cells`: a particle whose
points all fall into one cell, the common case when it is smaller than a cell, is seen from its bounding box
alone), which the two sums then read: the drag needs the voidfraction of the particle's cell, which needs every
particle's deposit first (and, on several MPI ranks, the sum over ranks in between: each rank
deposits its own atoms, `comm.Allreduce` adds the cell arrays). The buffers are allocated once
(the per-particle scratch grows with the rank's atom count), so a step allocates nothing.
"""

from __future__ import annotations

import math
import time
from typing import Any, NamedTuple

import numba
import numpy as np

from cfdem_collapse.coupler.dem_library import AtomViews
from cfdem_collapse.coupler.models import DIVIDED_POINTS, BoxMesh, difelice_scalar
from cfdem_collapse.coupler.settings import CouplingSettings
from cfdem_collapse.scene.definition import ModelType
from cfdem_collapse.scene.scaling import G

__all__ = [
    "DIVIDED_TABLES",
    "GROWTH",
    "Exchange",
    "MarkerTables",
    "deposit_solid",
    "drag_and_deposit",
    "finish_cell_fields",
    "marker_cells",
    "marker_tables",
    "voidfraction_of",
]

#: Spare capacity of the per-particle scratch when it grows (atoms migrate between ranks).
GROWTH = 1.25


class MarkerTables(NamedTuple):
    """The marker points of a unit sphere (`models.DIVIDED_POINTS`) as `marker_cells` reads them."""

    points: np.ndarray  #: (m, 3) the points
    reach: np.ndarray  #: (3,) how far they reach from the centre along each axis, in radii
    levels: np.ndarray  #: (3, m) the distinct coordinates along each axis, ascending (the first n_levels[a] of row a)
    n_levels: np.ndarray  #: (3,) how many distinct coordinates each axis has
    #: (3, m + 1): beyond[a, t] has bit j set where point j's coordinate along a is at least levels[a, t]
    #: (0 from t = n_levels[a] on)
    beyond: np.ndarray
    every: int  #: the bits of all m points


def marker_tables(points: np.ndarray) -> MarkerTables:
    """`MarkerTables` of marker points (m, 3) in units of the radius (m <= 32: a bit per point)."""
    m = len(points)
    if m > 32:
        raise ValueError(f"{m} marker points: at most 32 (one bit each)")
    levels, n_levels = np.empty((3, m)), np.empty(3, np.int64)
    beyond = np.zeros((3, m + 1), np.int64)
    for a in range(3):
        distinct, rank = np.unique(points[:, a], return_inverse=True)
        n_levels[a] = len(distinct)
        levels[a] = np.concatenate([distinct, np.full(m - len(distinct), distinct[-1])])
        for t in range(len(distinct)):
            beyond[a, t] = sum(1 << j for j in range(m) if rank[j] >= t)
    return MarkerTables(points, np.abs(points).max(axis=0), levels, n_levels, beyond, 2**m - 1)


@numba.njit(cache=True, inline="always")
def _popcount(bits):
    """The number of set bits of 0 <= bits < 2^32 (the parallel bit count; LLVM compiles it to one instruction
    where the CPU has one)."""
    bits = bits - ((bits >> 1) & 0x55555555)
    bits = (bits & 0x33333333) + ((bits >> 2) & 0x33333333)
    bits = (bits + (bits >> 4)) & 0x0F0F0F0F
    return ((bits * 0x01010101) & 0xFFFFFFFF) >> 24


#: The divided voidfraction's 29 marker points.
DIVIDED_TABLES = marker_tables(DIVIDED_POINTS)


@numba.njit(cache=True, inline="always")
def _cell_index(p, inv_h):
    """The index of the cell layer holding coordinate p (cells of edge 1 / inv_h from 0)."""
    return np.int64(math.floor(p * inv_h))


@numba.njit(cache=True, inline="always")
def _first_across(x, r, inv_h, lo, levels, n):
    """The first of the n ascending levels v whose point x + r v lies beyond cell layer lo (n if none).

    The layer of x + r v, ``floor((x + r v) / h)``, does not decrease with v (each rounded operation keeps the
    order of its operands), so the points of a particle that spans two layers change layer once along each axis:
    a bisection finds where, with the same floors the points themselves would give."""
    first, last = 0, n
    while first < last:
        mid = (first + last) // 2
        if _cell_index(x + r * levels[mid], inv_h) > lo:
            last = mid
        else:
            first = mid + 1
    return first


@numba.njit(cache=True, error_model="numpy")
def marker_cells(x, radius, tables, nx, ny, nz, h, uniq, count, n_cells, centre):
    """Per particle i: the distinct cells of its marker points (`MarkerTables`), uniq[i, :k], the points in each,
    count[i, :k], and k = n_cells[i]; its centre cell, centre[i].

    The cells are those of `models.divided_marker_cells` (the same floor of each coordinate): a point outside
    the mesh in x or y is lumped into the centre cell, a particle whose centre is outside has centre -1 and
    k = 0; z wraps (periodic). A particle's bounding box (centre +- radius x reach) spans at most two cell
    layers along an axis when it is smaller than a cell: a point's cell is then one of at most 8, counted by its
    offset from the box's lowest corner: along each axis the box crosses, the points beyond the first layer are
    those whose coordinate is at least the first level across it (`_first_across`), a set of bits
    (`MarkerTables.beyond`), and the points of a corner are counted from the three axes' sets."""
    pts, reach, levels, n_levels, beyond, every = tables
    n, m = uniq.shape[0], pts.shape[0]
    inv_h = 1.0 / h
    lo, span = np.empty(3, np.int64), np.empty(3, np.int64)
    upper = np.empty(3, np.int64)  # the points beyond the lowest layer along each axis, a bit each
    for i in range(n):
        r = radius[i]
        ix, iy = _cell_index(x[i, 0], inv_h), _cell_index(x[i, 1], inv_h)
        iz = _cell_index(x[i, 2], inv_h) % nz
        if ix < 0 or ix >= nx or iy < 0 or iy >= ny:
            centre[i], n_cells[i] = -1, 0
            continue
        c0 = ix + nx * (iy + ny * iz)
        centre[i] = c0
        narrow = True
        for a in range(3):
            lo[a] = _cell_index(x[i, a] - r * reach[a], inv_h)
            span[a] = _cell_index(x[i, a] + r * reach[a], inv_h) - lo[a]
            narrow = narrow and span[a] <= 1
        if narrow:
            for a in range(3):
                upper[a] = beyond[a, _first_across(x[i, a], r, inv_h, lo[a], levels[a], n_levels[a])] if span[a] else 0
            k = 0
            for code in range(8):
                bits = every
                for a in range(3):
                    bits &= upper[a] if code & (1 << a) else ~upper[a]
                points_in = _popcount(bits)
                if points_in == 0:
                    continue
                px, py = lo[0] + (code & 1), lo[1] + ((code >> 1) & 1)
                pz = (lo[2] + ((code >> 2) & 1)) % nz
                c = px + nx * (py + ny * pz) if 0 <= px < nx and 0 <= py < ny else c0
                q = 0
                while q < k and uniq[i, q] != c:  # a lumped point's cell may be the centre's, already counted
                    q += 1
                if q == k:
                    uniq[i, k], count[i, k] = c, 0
                    k += 1
                count[i, q] += points_in
            n_cells[i] = k
            continue
        k = 0
        for j in range(m):  # a particle larger than a cell: each point's cell, each distinct cell once
            px = _cell_index(x[i, 0] + r * pts[j, 0], inv_h)
            py = _cell_index(x[i, 1] + r * pts[j, 1], inv_h)
            pz = _cell_index(x[i, 2] + r * pts[j, 2], inv_h) % nz
            c = px + nx * (py + ny * pz) if 0 <= px < nx and 0 <= py < ny else c0
            q = 0
            while q < k and uniq[i, q] != c:
                q += 1
            if q == k:
                uniq[i, k], count[i, k] = c, 0
                k += 1
            count[i, q] += 1
        n_cells[i] = k


@numba.njit(cache=True)
def deposit_solid(uniq, count, n_cells, radius, weight, solid):
    """solid_c = sum_i w_ic V_i over the particles whose centre is in the mesh (`marker_cells`)."""
    solid[:] = 0.0
    for i in range(uniq.shape[0]):
        vw = 4.0 / 3.0 * math.pi * radius[i] ** 3 * weight
        for q in range(n_cells[i]):
            solid[uniq[i, q]] += count[i, q] * vw


@numba.njit(cache=True)
def voidfraction_of(solid, cell_volume, alpha_min, eps):
    """eps_c = max(1 - solid_c / V_c, alphaMin) (dividedVoidFraction.C)."""
    for c in range(solid.shape[0]):
        eps[c] = max(1.0 - solid[c] / cell_volume, alpha_min)


@numba.njit(cache=True, error_model="numpy")
def drag_and_deposit(
    uniq,
    count,
    n_cells,
    centre,
    v,
    radius,
    eps,
    u_cell,
    grad_p,
    div_tau,
    rho_f,
    nu,
    model_b,
    buoyancy,
    weight,
    ksl,
    uf,
    force,
    ksum,
    kv,
    vv,
):
    """Per particle: K_i, uf, dragforce written in place; per cell: sum w K_i, sum w K_i v_i, sum w V_i v_i.
    ``model_b``: K_i / eps and no gradP / viscous force (modelType B); ``buoyancy``: Archimedes' force."""
    ksum[:] = 0.0
    kv[:] = 0.0
    vv[:] = 0.0
    for i in range(centre.shape[0]):
        c = centre[i]
        if c < 0:
            ksl[i] = 0.0
            for a in range(3):
                uf[i, a] = 0.0
                force[i, a] = 0.0
            continue
        r = radius[i]
        volume = 4.0 / 3.0 * math.pi * r**3
        speed2 = 0.0
        for a in range(3):
            slip = u_cell[c, a] - v[i, a]
            speed2 += slip * slip
        k = difelice_scalar(2.0 * r, eps[c], math.sqrt(speed2), rho_f, nu)
        if model_b:
            k /= eps[c]
        ksl[i] = k
        for a in range(3):
            uf[i, a] = u_cell[c, a]
            force[i, a] = 0.0 if model_b else volume * (-rho_f * grad_p[c, a] + div_tau[c, a])  # gradP + visc
        if buoyancy:
            force[i, 1] += rho_f * volume * G  # Archimedes: -rho_f V g with g = (0, -G, 0)
        for q in range(n_cells[i]):
            w = count[i, q] * weight * k
            wv = count[i, q] * weight * volume
            cq = uniq[i, q]
            ksum[cq] += w
            for a in range(3):
                kv[cq, a] += w * v[i, a]
                vv[cq, a] += wv * v[i, a]


@numba.njit(cache=True)
def finish_cell_fields(ksum, kv, vv, cell_volume, ksl_cell, us_k, js):
    """K_sl = ksum / V_c; Us_K = kv / ksum where ksum > 0, else 0; j_s = vv / V_c."""
    for c in range(ksum.shape[0]):
        ksl_cell[c] = ksum[c] / cell_volume
        for a in range(3):
            js[c, a] = vv[c, a] / cell_volume
            us_k[c, a] = kv[c, a] / ksum[c] if ksum[c] > 0 else 0.0


class Exchange:
    """The exchange of one rank, with its buffers (cell arrays in blockMesh order, x fastest).

    ``settings``: the fluid (rho_f, nu), alphaMin, couplingProperties' modelType (see the module docstring)
    and whether the grains get Archimedes' force (`CouplingSettings`). ``comm`` (mpi4py communicator, or
    None for one process): the cell sums are added over its ranks, so every rank ends with the same eps,
    K_sl and Us_K. ``eps`` alternates between two buffers, so
    the previous step's voidfraction stays valid for the fluid's alpha_old.
    """

    def __init__(self, mesh: BoxMesh, settings: CouplingSettings, comm: Any = None) -> None:
        self.mesh, self.settings = mesh, settings
        self.rho_f, self.nu, self.alpha_min = settings.rho_f, settings.nu, settings.alpha_min
        self.model_b = settings.model_type is ModelType.B
        self.buoyancy = settings.buoyancy
        self.comm = comm if comm is not None and comm.size > 1 else None
        n = mesh.n_cells
        self.solid = np.zeros(n)
        self._eps = (np.ones(n), np.ones(n))
        self._current = 0
        self.ksum = np.zeros(n)
        self.kv = np.zeros((n, 3))
        self.ksl = np.zeros(n)  #: K_sl per cell, kg m^-3 s^-1
        self.us_k = np.zeros((n, 3))  #: K-weighted particle velocity per cell, m/s
        self.vv = np.zeros((n, 3))
        self.js = np.zeros((n, 3))  #: grains' volume flux per cell, sum_i w_ic V_i v_i / V_c, m/s
        self._uniq = np.empty((0, len(DIVIDED_POINTS)), np.int64)
        self._count = np.empty((0, len(DIVIDED_POINTS)), np.int64)
        self._n_cells = np.empty(0, np.int64)
        self._centre = np.empty(0, np.int64)
        self.reduce_time = 0.0  #: wall time spent in the MPI sums, s (cumulative)
        # load (or compile) the kernels now, not in the first coupling step: an exchange of no atoms
        zero, none = np.zeros((mesh.n_cells, 3)), np.empty((0, 3))
        self.compute(AtomViews(none, none, np.empty(0), none, np.empty(0), none), zero, zero, zero)
        self.reduce_time = 0.0

    @property
    def eps(self) -> np.ndarray:
        """Voidfraction of the last `compute`."""
        return self._eps[self._current]

    @property
    def eps_previous(self) -> np.ndarray:
        """Voidfraction of the `compute` before (all ones before the second)."""
        return self._eps[1 - self._current]

    def _scratch(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(uniq, count, n_cells, centre) of `marker_cells` for n particles."""
        if n > len(self._centre):
            capacity = max(n, int(GROWTH * len(self._centre)))
            self._uniq = np.empty((capacity, len(DIVIDED_POINTS)), np.int64)
            self._count = np.empty((capacity, len(DIVIDED_POINTS)), np.int64)
            self._n_cells = np.empty(capacity, np.int64)
            self._centre = np.empty(capacity, np.int64)
        return self._uniq[:n], self._count[:n], self._n_cells[:n], self._centre[:n]

    def _sum_over_ranks(self, *arrays: np.ndarray) -> None:
        if self.comm is None:
            return
        from mpi4py import MPI

        start = time.perf_counter()
        for array in arrays:
            self.comm.Allreduce(MPI.IN_PLACE, array, op=MPI.SUM)
        self.reduce_time += time.perf_counter() - start

    def compute(self, atoms: AtomViews, u_cell: np.ndarray, grad_p: np.ndarray, div_tau: np.ndarray) -> None:
        """The exchange of this rank's atoms with the fluid fields (n_cells, 3) of t_k.

        Writes atoms.ksl, atoms.uf, atoms.dragforce (LIGGGHTS' arrays) and this object's eps,
        ksl, us_k, js. Collective over ``comm``: every rank must call it.
        """
        mesh = self.mesh
        weight = 1.0 / len(DIVIDED_POINTS)
        uniq, count, n_cells, centre = self._scratch(len(atoms.radius))
        marker_cells(
            atoms.x, atoms.radius, DIVIDED_TABLES, mesh.nx, mesh.ny, mesh.nz, float(mesh.h), uniq, count, n_cells,
            centre,
        )  # fmt: skip
        deposit_solid(uniq, count, n_cells, atoms.radius, weight, self.solid)
        self._sum_over_ranks(self.solid)
        self._current = 1 - self._current
        voidfraction_of(self.solid, mesh.cell_volume, self.alpha_min, self.eps)
        drag_and_deposit(
            uniq,
            count,
            n_cells,
            centre,
            atoms.v,
            atoms.radius,
            self.eps,
            u_cell,
            grad_p,
            div_tau,
            self.rho_f,
            self.nu,
            self.model_b,
            self.buoyancy,
            weight,
            atoms.ksl,
            atoms.uf,
            atoms.dragforce,
            self.ksum,
            self.kv,
            self.vv,
        )
        self._sum_over_ranks(self.ksum, self.kv, self.vv)
        finish_cell_fields(self.ksum, self.kv, self.vv, mesh.cell_volume, self.ksl, self.us_k, self.js)
