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
share a cell are added as one term, count x weight, so the round-off differs from the per-point sum). It takes
two compiled passes: the drag needs the voidfraction of the particle's cell, which needs every
particle's deposit first (and, on several MPI ranks, the sum over ranks in between: each rank
deposits its own atoms, `comm.Allreduce` adds the cell arrays). The buffers are allocated once
(the per-particle scratch grows with the rank's atom count), so a step allocates nothing.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numba
import numpy as np

from cfdem_collapse.coupler.dem_library import AtomViews
from cfdem_collapse.coupler.models import DIVIDED_POINTS, BoxMesh, difelice_scalar, divided_marker_cells
from cfdem_collapse.coupler.settings import CouplingSettings
from cfdem_collapse.scene.definition import ModelType
from cfdem_collapse.scene.scaling import G

__all__ = [
    "GROWTH",
    "Exchange",
    "deposit_solid",
    "distinct_cells",
    "drag_and_deposit",
    "finish_cell_fields",
    "voidfraction_of",
]

#: Spare capacity of the per-particle scratch when it grows (atoms migrate between ranks).
GROWTH = 1.25


@numba.njit(cache=True)
def distinct_cells(cells, i, uniq, count):
    """The k distinct cells of particle i's marker points into uniq[:k], how many points each in count[:k].

    A grain's 29 points fall into a few cells (1 to 8 when it is smaller than a cell), so the
    deposits add once per distinct cell instead of once per point."""
    k = 0
    for j in range(cells.shape[1]):
        c = cells[i, j]
        q = 0
        while q < k and uniq[q] != c:
            q += 1
        if q == k:
            uniq[k] = c
            count[k] = 0
            k += 1
        count[q] += 1
    return k


@numba.njit(cache=True)
def deposit_solid(cells, radius, weight, solid):
    """solid_c = sum_i w_ic V_i over the particles whose centre is in the mesh (cells[i, 0] >= 0)."""
    solid[:] = 0.0
    uniq = np.empty(cells.shape[1], np.int64)
    count = np.empty(cells.shape[1], np.int64)
    for i in range(cells.shape[0]):
        if cells[i, 0] < 0:
            continue
        vw = 4.0 / 3.0 * math.pi * radius[i] ** 3 * weight
        for q in range(distinct_cells(cells, i, uniq, count)):
            solid[uniq[q]] += count[q] * vw


@numba.njit(cache=True)
def voidfraction_of(solid, cell_volume, alpha_min, eps):
    """eps_c = max(1 - solid_c / V_c, alphaMin) (dividedVoidFraction.C)."""
    for c in range(solid.shape[0]):
        eps[c] = max(1.0 - solid[c] / cell_volume, alpha_min)


@numba.njit(cache=True, error_model="numpy")
def drag_and_deposit(
    cells,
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
    uniq = np.empty(cells.shape[1], np.int64)
    count = np.empty(cells.shape[1], np.int64)
    for i in range(cells.shape[0]):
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
        for q in range(distinct_cells(cells, i, uniq, count)):
            w = count[q] * weight * k
            wv = count[q] * weight * volume
            cq = uniq[q]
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
        self._cells = np.empty((0, len(DIVIDED_POINTS)), np.int64)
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

    def _scratch(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        if n > len(self._centre):
            capacity = max(n, int(GROWTH * len(self._centre)))
            self._cells = np.empty((capacity, len(DIVIDED_POINTS)), np.int64)
            self._centre = np.empty(capacity, np.int64)
        return self._cells[:n], self._centre[:n]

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
        cells, centre = self._scratch(len(atoms.radius))
        divided_marker_cells(
            atoms.x, atoms.radius, DIVIDED_POINTS, mesh.nx, mesh.ny, mesh.nz, float(mesh.h), cells, centre
        )
        deposit_solid(cells, atoms.radius, weight, self.solid)
        self._sum_over_ranks(self.solid)
        self._current = 1 - self._current
        voidfraction_of(self.solid, mesh.cell_volume, self.alpha_min, self.eps)
        drag_and_deposit(
            cells,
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
