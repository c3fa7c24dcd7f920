"""Fluid-particle coupling models of cfdemSolverPiso, on the scene's structured box mesh.

Sources: CFDEMcoupling-PUBLIC 3.8's voidFractionModel (dividedVoidFraction.C,
centreVoidFraction.C), averagingModel (dense.C) and forceModel (DiFeliceDrag.C)
sources; J19 is the reference paper. Everything is
vectorised over particles; cells are numbered as blockMesh numbers them, x
fastest, then y, then z (flat = ix + nx (iy + ny iz)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

__all__ = [
    "DIVIDED_POINTS",
    "INNER_SHELL",
    "OUTER_SHELL",
    "BoxMesh",
    "ParticleCells",
    "cell_average",
    "cell_sum",
    "centre",
    "difelice_coefficient",
    "difelice_scalar",
    "divided",
    "divided_cells",
    "divided_marker_cells",
    "voidfraction",
]

#: Sub-sphere radii of the `divided` model, as fractions of R: the centre plus two
#: shells of 14 points at the centroid radii of three equal-volume parts (dividedVoidFraction.C).
_R1, _R2 = (1 / 29) ** (1 / 3), (15 / 29) ** (1 / 3)
INNER_SHELL = 0.75 * (_R2**4 - _R1**4) / (_R2**3 - _R1**3)  # 0.6276
OUTER_SHELL = 0.75 * (1 - _R2**4) / (1 - _R2**3)  # 0.9085


def _shell_directions() -> np.ndarray:
    """8 diagonal directions (theta = 45/135 deg, zeta = 45 + k 90 deg) and the 6 axis directions."""
    diagonal = [
        (math.sin(t) * math.cos(z), math.sin(t) * math.sin(z), math.cos(t))
        for t in (math.pi / 4, 3 * math.pi / 4)
        for z in (math.pi / 4 + k * math.pi / 2 for k in range(4))
    ]
    axes = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]
    return np.array(diagonal + axes, dtype=float)


#: The 29 marker points of a unit sphere (centre first).
DIVIDED_POINTS = np.vstack([np.zeros((1, 3)), INNER_SHELL * _shell_directions(), OUTER_SHELL * _shell_directions()])


@dataclass(frozen=True)
class BoxMesh:
    """Uniform box mesh [0, L] x [0, H] x [0, W] of cubic cells of edge h, periodic in z."""

    nx: int
    ny: int
    nz: int
    h: float

    @property
    def n_cells(self) -> int:
        return self.nx * self.ny * self.nz

    @property
    def cell_volume(self) -> float:
        return self.h**3

    def cell_of(self, points: np.ndarray) -> np.ndarray:
        """Flat cell index of each point; -1 outside the box in x or y (z wraps: periodic)."""
        ijk = np.floor(points / self.h).astype(np.int64)
        ix, iy = ijk[:, 0], ijk[:, 1]
        iz = np.mod(ijk[:, 2], self.nz)
        inside = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
        return np.where(inside, ix + self.nx * (iy + self.ny * iz), -1)

    def cell_centres(self) -> np.ndarray:
        """Centres (n_cells, 3) in flat order."""
        iz, iy, ix = np.meshgrid(np.arange(self.nz), np.arange(self.ny), np.arange(self.nx), indexing="ij")
        return (np.stack([ix.ravel(), iy.ravel(), iz.ravel()], axis=1) + 0.5) * self.h


@dataclass(frozen=True)
class ParticleCells:
    """Where each particle's volume sits: (particle, cell, weight) triples and the centre cells."""

    particle: np.ndarray  # (m,) particle index of each triple
    cell: np.ndarray  # (m,) cell index
    weight: np.ndarray  # (m,) fraction of the particle volume in that cell
    centre: np.ndarray  # (n,) centre cell of each particle (-1: outside the mesh)


@numba.njit(cache=True, error_model="numpy")
def divided_marker_cells(x, radius, pts, nx, ny, nz, h, cells, centre):
    """cells[i, j] = flat cell of marker point j of particle i (points outside lumped into the
    centre cell; a particle whose centre is outside has all -1); centre[i] = its centre cell."""
    n, m = cells.shape
    inv_h = 1.0 / h
    for i in range(n):
        r = radius[i]
        for j in range(m):
            ix = np.int64(math.floor((x[i, 0] + r * pts[j, 0]) * inv_h))
            iy = np.int64(math.floor((x[i, 1] + r * pts[j, 1]) * inv_h))
            iz = np.int64(math.floor((x[i, 2] + r * pts[j, 2]) * inv_h))
            if iz < 0 or iz >= nz:
                iz = iz % nz  # periodic z (Python/np.mod semantics: 0 <= iz < nz)
            if ix >= 0 and ix < nx and iy >= 0 and iy < ny:
                c = ix + nx * (iy + ny * iz)
            else:
                c = -1
            if j == 0:
                centre[i] = c
                if c < 0:
                    for jj in range(m):
                        cells[i, jj] = -1
                    break
            elif c < 0:
                c = centre[i]
            cells[i, j] = c


def divided_cells(x: np.ndarray, radius: np.ndarray, mesh: BoxMesh) -> tuple[np.ndarray, np.ndarray]:
    """(cells (n, 29), centre (n,)) of the `divided` model: the flat cell of each marker point
    (outside points lumped into the centre cell; all -1 for a particle whose centre is outside)."""
    x = np.ascontiguousarray(x, dtype=float)
    radius = np.ascontiguousarray(radius, dtype=float)
    cells = np.empty((len(radius), len(DIVIDED_POINTS)), np.int64)
    centre = np.empty(len(radius), np.int64)
    divided_marker_cells(x, radius, DIVIDED_POINTS, mesh.nx, mesh.ny, mesh.nz, float(mesh.h), cells, centre)
    return cells, centre


def divided(x: np.ndarray, radius: np.ndarray, mesh: BoxMesh) -> ParticleCells:
    """The `divided` voidfraction model (dividedVoidFraction.C): 29 equal-volume marker points per sphere.

    Each marker point found in the mesh carries 1/29 of the volume to its
    cell; points outside are lumped into the centre cell. A particle whose
    centre is outside the mesh carries nothing (dividedVoidFraction.C).
    """
    n = len(radius)
    cells, centre = divided_cells(x, radius, mesh)
    keep = centre >= 0
    particle = np.repeat(np.arange(n), len(DIVIDED_POINTS)).reshape(n, -1)[keep].ravel()
    weight = np.full(particle.shape, 1.0 / len(DIVIDED_POINTS))
    return ParticleCells(particle, cells[keep].ravel(), weight, centre)


def centre(x: np.ndarray, radius: np.ndarray, mesh: BoxMesh) -> ParticleCells:
    """The `centre` voidfraction model (centreVoidFraction.C): all of the volume in the centre cell."""
    cells = mesh.cell_of(x)
    keep = cells >= 0
    index = np.arange(len(radius))[keep]
    return ParticleCells(index, cells[keep], np.ones(len(index)), cells)


def voidfraction(cells: ParticleCells, radius: np.ndarray, mesh: BoxMesh, alpha_min: float) -> np.ndarray:
    """Cell voidfraction eps = 1 - sum_i w_ic V_i / V_c, clipped at alphaMin (dividedVoidFraction.C)."""
    volume = 4.0 / 3.0 * math.pi * radius[cells.particle] ** 3 * cells.weight
    solid = np.bincount(cells.cell, weights=volume, minlength=mesh.n_cells) / mesh.cell_volume
    return np.maximum(1.0 - solid, alpha_min)


def cell_average(cells: ParticleCells, values: np.ndarray, weights: np.ndarray, mesh: BoxMesh) -> np.ndarray:
    """Per-cell average of per-particle vectors, weighted by w_ic * weights_i; 0 in empty cells.

    With weights = 1 this is the `dense` averaging of Us (dense.C); with
    weights = K_i it is the drag-weighted particle velocity of the momentum source.
    """
    w = cells.weight * weights[cells.particle]
    total = np.bincount(cells.cell, weights=w, minlength=mesh.n_cells)
    out = np.zeros((mesh.n_cells, values.shape[1]))
    for k in range(values.shape[1]):
        out[:, k] = np.bincount(cells.cell, weights=w * values[cells.particle, k], minlength=mesh.n_cells)
    filled = total > 0
    out[filled] /= total[filled, None]
    return out


def cell_sum(cells: ParticleCells, values: np.ndarray, mesh: BoxMesh) -> np.ndarray:
    """sum_i w_ic values_i per cell."""
    return np.bincount(cells.cell, weights=cells.weight * values[cells.particle], minlength=mesh.n_cells)


@numba.njit(cache=True, error_model="numpy")
def difelice_scalar(d: float, eps: float, speed: float, rho_f: float, nu: float) -> float:
    """Di Felice K_i (kg/s) of one particle of diameter d at voidfraction eps and slip speed |u_r|;
    the formula of `difelice_coefficient` (DiFeliceDrag.C), compiled for the exchange kernels."""
    re = eps * d * speed / nu
    chi = 3.7 - 0.65 * math.exp(-0.5 * (1.5 - math.log10(re)) ** 2) if re > 0 else 3.7
    cd_speed = (0.63 * math.sqrt(speed) + 4.8 * math.sqrt(nu / (eps * d))) ** 2
    return 0.125 * rho_f * math.pi * d**2 * eps ** (2.0 - chi) * cd_speed


_difelice_ufunc = numba.vectorize(["float64(float64, float64, float64, float64, float64)"], cache=True)(
    difelice_scalar.py_func
)


def difelice_coefficient(d: np.ndarray, eps: np.ndarray, u_rel: np.ndarray, rho_f: float, nu: float) -> np.ndarray:
    """Di Felice drag coefficient K_i (kg/s), F_i = K_i (u_f - v_i) (J19 eqs. C.10-C.12; DiFeliceDrag.C).

        Re_p = eps d |u_r| / nu,  C_d = (0.63 + 4.8 / sqrt(Re_p))^2,
        chi = 3.7 - 0.65 exp(-(1.5 - log10 Re_p)^2 / 2),
        K = (1/8) C_d rho_f pi d^2 eps^(2 - chi) |u_r|.

    C_d |u_r| is evaluated as (0.63 sqrt|u_r| + 4.8 sqrt(nu / (eps d)))^2, which
    is finite as Re_p -> 0, where K -> 2.88 pi rho_f nu d eps^(1 - chi) with
    chi = 3.7 (0.96 x Stokes drag at eps = 1).
    """
    speed = np.linalg.norm(u_rel, axis=-1)
    return _difelice_ufunc(d, eps, speed, rho_f, nu)
