"""The compiled exchange against the reference numpy models (same sums, same per-particle coupling)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cfdem_collapse.coupler import models
from cfdem_collapse.coupler.dem_library import AtomViews
from cfdem_collapse.coupler.exchange import DIVIDED_TABLES, Exchange, marker_cells
from cfdem_collapse.coupler.models import BoxMesh
from cfdem_collapse.coupler.settings import CouplingSettings
from cfdem_collapse.scene.scaling import G

pytestmark = pytest.mark.solver

MESH = BoxMesh(nx=6, ny=5, nz=4, h=2e-3)
RHO_F, NU, ALPHA_MIN = 1000.0, 1e-6, 0.3


def atoms(n: int, rng: np.random.Generator, radii: tuple[float, float] = (0.3e-3, 0.6e-3)) -> AtomViews:
    """n grains of radius in `radii`, some outside the mesh in x (no deposit) and beyond [0, W) in z (periodic)."""
    x = rng.uniform([-1e-3, 1e-3, -2e-3], [13e-3, 9e-3, 10e-3], (n, 3))
    return AtomViews(
        x=x,
        v=rng.normal(0, 0.1, (n, 3)),
        radius=rng.uniform(*radii, n),
        dragforce=np.full((n, 3), np.nan),
        ksl=np.full(n, np.nan),
        uf=np.full((n, 3), np.nan),
    )


@pytest.mark.parametrize(
    ("model_type", "buoyancy", "n", "radii"),
    [
        ("A", True, 300, (0.3e-3, 0.6e-3)),
        ("B", True, 300, (0.3e-3, 0.6e-3)),
        ("A", False, 300, (0.3e-3, 0.6e-3)),
        ("A", True, 40, (0.8e-3, 1.6e-3)),  # grains up to 1.6 cells across: their points span three cell layers
    ],
)
def test_exchange_matches_the_reference_models(
    model_type: str, buoyancy: bool, n: int, radii: tuple[float, float]
) -> None:
    """Model A: K_i of DiFeliceDrag.C, gradP + visc + Archimedes; model B: K_i / eps, Archimedes alone;
    without the Archimedes model (fluid.archimedes false) the grains get no buoyancy."""
    rng = np.random.default_rng(1)
    grains = atoms(n, rng, radii)
    u, grad_p, div_tau = (rng.normal(0, s, (MESH.n_cells, 3)) for s in (0.05, 10.0, 3.0))
    settings = CouplingSettings(
        rho_f=RHO_F, nu=NU, dt=1e-5, alpha_min=ALPHA_MIN, model_type=model_type, buoyancy=buoyancy
    )
    exchange = Exchange(MESH, settings)
    exchange.compute(grains, u, grad_p, div_tau)

    cells = models.divided(grains.x, grains.radius, MESH)
    eps = models.voidfraction(cells, grains.radius, MESH, ALPHA_MIN)
    assert np.allclose(exchange.eps, eps, rtol=0, atol=1e-14)
    inside = cells.centre >= 0
    assert 0 < inside.sum() < len(inside)
    centre = np.where(inside, cells.centre, 0)
    k = models.difelice_coefficient(2 * grains.radius, eps[centre], u[centre] - grains.v, RHO_F, NU)
    k = np.where(inside, k, 0.0) / (eps[centre] if model_type == "B" else 1.0)
    assert np.allclose(grains.ksl, k, rtol=1e-13, atol=0)
    assert np.array_equal(grains.uf, np.where(inside[:, None], u[centre], 0.0))
    volume = 4 / 3 * math.pi * grains.radius**3
    force = volume[:, None] * (-RHO_F * grad_p[centre] + div_tau[centre]) * (model_type == "A")
    force[:, 1] += RHO_F * volume * G * buoyancy
    assert np.allclose(grains.dragforce, np.where(inside[:, None], force, 0.0), rtol=1e-13, atol=0)
    assert np.allclose(exchange.ksl, models.cell_sum(cells, k, MESH) / MESH.cell_volume, rtol=1e-13, atol=0)
    us_k = models.cell_average(cells, grains.v, k, MESH)
    assert np.allclose(exchange.us_k, us_k, rtol=1e-12, atol=1e-15)
    # the grains' volume flux alpha_s Us (dense.C's volume average) of useDDTvoidfraction a
    js = np.stack([models.cell_sum(cells, volume * grains.v[:, a], MESH) for a in range(3)], axis=1)
    assert np.allclose(exchange.js, js / MESH.cell_volume, rtol=1e-12, atol=1e-18)


def test_exchange_keeps_the_previous_voidfraction_and_grows_its_scratch() -> None:
    rng = np.random.default_rng(2)
    exchange = Exchange(MESH, CouplingSettings(rho_f=RHO_F, nu=NU, dt=1e-5, alpha_min=ALPHA_MIN))
    zero = np.zeros((MESH.n_cells, 3))
    first = atoms(10, rng)
    exchange.compute(first, zero, zero, zero)
    eps_first = exchange.eps.copy()
    second = atoms(200, rng)  # more atoms than the scratch held
    exchange.compute(second, zero, zero, zero)
    assert np.array_equal(exchange.eps_previous, eps_first)
    solid = np.sum((1 - exchange.eps) * MESH.cell_volume)
    inside = models.divided(second.x, second.radius, MESH).centre >= 0
    assert solid == pytest.approx(np.sum(4 / 3 * np.pi * second.radius[inside] ** 3), rel=1e-12)


@pytest.mark.parametrize("diameter_over_h", [0.33, 0.9, 1.6])
def test_marker_cells_are_the_cells_of_each_point(diameter_over_h: float) -> None:
    """The cells and point counts `marker_cells` finds (the points beyond a face found by bisection, the counts from
    bit sets) are those of each marker point's own floor (`models.divided_marker_cells`), also for grains whose
    centre or bounding box lies on a cell face or one rounding step either side of it."""
    rng = np.random.default_rng(3)
    n, h = 3000, MESH.h
    d = diameter_over_h * h
    x = rng.uniform([-d, 0.0, -h], [MESH.nx * h + d, MESH.ny * h, (MESH.nz + 1) * h], (n, 3))
    faces = rng.integers(0, MESH.ny, (n // 2, 3)) * h  # half of them on a face, or on a face +- d/2
    x[: n // 2] = faces + rng.choice([0.0, 0.5 * d, -0.5 * d], (n // 2, 3))
    x[: n // 2 : 3] = np.nextafter(x[: n // 2 : 3], np.inf)
    x[1 : n // 2 : 3] = np.nextafter(x[1 : n // 2 : 3], -np.inf)
    radius = 0.5 * d * rng.uniform(0.9, 1.1, n)
    expected, centre_expected = models.divided_cells(x, radius, MESH)

    m = len(models.DIVIDED_POINTS)
    uniq, count = np.full((n, m), -1, np.int64), np.zeros((n, m), np.int64)
    n_cells, centre = np.empty(n, np.int64), np.empty(n, np.int64)
    marker_cells(x, radius, DIVIDED_TABLES, MESH.nx, MESH.ny, MESH.nz, h, uniq, count, n_cells, centre)
    assert np.array_equal(centre, centre_expected)
    for i in range(n):
        if centre[i] < 0:
            assert n_cells[i] == 0
            continue
        cells, points = np.unique(expected[i], return_counts=True)
        found = dict(zip(uniq[i, : n_cells[i]], count[i, : n_cells[i]], strict=True))
        assert found == dict(zip(cells, points, strict=True)), i
