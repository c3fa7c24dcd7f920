"""Coupling models of the built-in coupler: voidfraction, averaging, Di Felice drag."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from cfdem_collapse.coupler import models
from cfdem_collapse.coupler.models import BoxMesh

MESH = BoxMesh(nx=6, ny=5, nz=4, h=2e-3)


def test_divided_points_split_the_sphere_volume() -> None:
    assert models.DIVIDED_POINTS.shape == (29, 3)
    assert models.INNER_SHELL == pytest.approx(0.6276, abs=1e-4)
    assert models.OUTER_SHELL == pytest.approx(0.9085, abs=1e-4)
    assert np.allclose(models.DIVIDED_POINTS.mean(axis=0), 0.0)  # symmetric: no spurious centroid shift


def test_voidfraction_conserves_solid_volume() -> None:
    rng = np.random.default_rng(0)
    n = 200
    r = rng.uniform(0.3e-3, 0.6e-3, n)
    x = rng.uniform([1e-3, 1e-3, -2e-3], [11e-3, 9e-3, 10e-3], (n, 3))  # z beyond [0, W): periodic
    cells = models.divided(x, r, MESH)
    per_particle = np.bincount(cells.particle, weights=cells.weight, minlength=n)
    assert np.allclose(per_particle, 1.0)
    eps = models.voidfraction(cells, r, MESH, alpha_min=0.0)
    solid = np.sum((1 - eps) * MESH.cell_volume)
    assert solid == pytest.approx(np.sum(4 / 3 * np.pi * r**3), rel=1e-12)


def test_voidfraction_lumps_outside_points_and_skips_outside_centres() -> None:
    r = np.array([0.5e-3, 0.5e-3])
    x = np.array([[0.2e-3, 5e-3, 3e-3], [-1e-3, 5e-3, 3e-3]])  # touching the wall x = 0; outside
    cells = models.divided(x, r, MESH)
    assert set(cells.particle) == {0}
    assert cells.centre[1] == -1
    eps = models.voidfraction(cells, r, MESH, alpha_min=0.0)
    assert np.sum(1 - eps) * MESH.cell_volume == pytest.approx(4 / 3 * np.pi * r[0] ** 3)


def test_alpha_min_clips_a_crowded_cell() -> None:
    r = np.full(40, 0.45e-3)
    x = np.tile([[1e-3, 1e-3, 1e-3]], (40, 1))  # 40 grains in one 8 mm^3 cell
    eps = models.voidfraction(models.centre(x, r, MESH), r, MESH, alpha_min=0.3)
    assert eps.min() == 0.3 and eps.max() == 1.0


def test_cell_average_weights() -> None:
    r = np.full(2, 0.2e-3)
    x = np.array([[1e-3, 1e-3, 1e-3], [1.2e-3, 1e-3, 1e-3]])
    v = np.array([[1.0, 0, 0], [3.0, 0, 0]])
    cells = models.centre(x, r, MESH)
    assert models.cell_average(cells, v, np.ones(2), MESH)[cells.centre[0], 0] == pytest.approx(2.0)
    assert models.cell_average(cells, v, np.array([1.0, 3.0]), MESH)[cells.centre[0], 0] == pytest.approx(2.5)


def test_difelice_limits() -> None:
    d, rho, nu = 1e-4, 10.0, 1e-5
    stokes = 3 * math.pi * rho * nu * d
    k0 = models.difelice_coefficient(np.array([d]), np.array([1.0]), np.zeros((1, 3)), rho, nu)
    assert k0[0] == pytest.approx(0.96 * stokes, rel=1e-12)  # Re_p -> 0 (DiFeliceDrag.C)
    fast = np.array([[0, 1e3, 0]])
    k = models.difelice_coefficient(np.array([d]), np.array([1.0]), fast, rho, nu)[0]
    cd = k * 1e3 / (0.5 * rho * 1e6 * math.pi * d**2 / 4)
    assert cd == pytest.approx((0.63 + 4.8 / math.sqrt(1e4)) ** 2, rel=1e-12)
    # A denser suspension drags harder: eps^(2 - chi) with chi ~ 3.7.
    dense = models.difelice_coefficient(np.array([d]), np.array([0.5]), np.zeros((1, 3)), rho, nu)[0]
    assert dense / k0[0] == pytest.approx(0.5 ** (1 - 3.7), rel=1e-12)


def test_difelice_terminal_velocity_of_settling_test() -> None:
    """CFDEM's settlingTestMPI: d = 0.1 mm, rho_p = 3000, rho_f = 10, nu = 1e-5 -> 0.1286 m/s."""
    d, rho_p, rho_f, nu = 1e-4, 3000.0, 10.0, 1e-5
    volume = math.pi / 6 * d**3
    weight = (rho_p - rho_f) * volume * 9.81

    def balance(v: float) -> float:
        k = models.difelice_coefficient(np.array([d]), np.array([1.0]), np.array([[0, v, 0]]), rho_f, nu)[0]
        return k * v - weight

    assert brentq(balance, 1e-6, 1.0) == pytest.approx(0.1286, abs=5e-4)
