"""The compiled stencil kernels against the stencil's definition, evaluated here point by point in NumPy.

The kernels take a row's neighbours along the last axis without the index table (only its two ends use
it); their sums must still be those of the definition in `kernels._row_neighbour_sums`, term by term in
the same order, so equal to the last bit, on every kind of axis: periodic or not, of 1, 2 or more cells
(the Gauss-Seidel sweep, whose rows are recurrences, equal to rounding).
"""

from __future__ import annotations

import numpy as np
import pytest

from cfdem_collapse.coupler.fluid import kernels
from cfdem_collapse.coupler.fluid.pressure import _gauss_seidel

CASES = [
    ((5, 4, 7), (False, False, False)),
    ((5, 4, 7), (True, False, True)),
    ((3, 6, 2), (False, True, False)),
    ((3, 6, 2), (False, False, True)),
    ((4, 3, 1), (False, False, True)),
    ((4, 3, 1), (True, True, False)),
]


def _random_stencil(shape, periodic, rng) -> kernels.Stencil:
    S = kernels.new_stencil(shape, np.array(periodic))
    S.diag[...] = 6.0 + rng.random(shape)
    S.lower[...] = -rng.random((3, *shape))
    S.upper[...] = -rng.random((3, *shape))
    for d in range(3):  # no neighbour beyond a non-periodic end
        if not periodic[d]:
            np.moveaxis(S.lower[d], d, 0)[0] = 0.0
            np.moveaxis(S.upper[d], d, 0)[-1] = 0.0
    return S


def _neighbour_sum(S: kernels.Stencil, x: np.ndarray, P: tuple[int, int, int]) -> float:
    """The definition at one point: sum_d lower x[P - e_d] + upper x[P + e_d], d = 0, 1, 2, in that order."""
    total = 0.0
    for d in range(3):
        n = x.shape[d]
        for side, coefficients in ((-1, S.lower), (1, S.upper)):
            q = list(P)
            q[d] = (q[d] + side) % n if S.periodic[d] else min(max(q[d] + side, 0), n - 1)
            total = total + coefficients[(d, *P)] * x[tuple(q)]
    return total


@pytest.mark.parametrize(("shape", "periodic"), CASES)
def test_row_kernels_equal_the_definition(shape, periodic) -> None:
    rng = np.random.default_rng(11)
    S = _random_stencil(shape, periodic, rng)
    x, b = rng.standard_normal(shape), rng.standard_normal(shape)
    sums = np.array([_neighbour_sum(S, x, P) for P in np.ndindex(shape)]).reshape(shape)
    out = np.empty(shape)
    kernels.apply_stencil(S, x, out)
    assert np.array_equal(out, S.diag * x + sums)
    kernels.off_diagonal_solve(S, b, x, out)
    assert np.array_equal(out, (b - sums) / S.diag)
    r = np.empty(shape)
    total = kernels.residual(S, b, x, r)
    assert np.array_equal(r, b - S.diag * x - sums)
    assert total == pytest.approx(np.abs(r).sum(), rel=1e-14)


@pytest.mark.parametrize(("shape", "periodic"), CASES)
@pytest.mark.parametrize("forward", [True, False])
def test_gauss_seidel_sweeps_point_by_point(shape, periodic, forward: bool) -> None:
    rng = np.random.default_rng(12)
    S = _random_stencil(shape, periodic, rng)
    x, b = rng.standard_normal(shape), rng.standard_normal(shape)
    expected, x0 = x.copy(), x.copy()
    points = list(np.ndindex(shape))
    for P in points if forward else points[::-1]:  # lexicographic, each point with its updated predecessors
        expected[P] = (b[P] - _neighbour_sum(S, expected, P)) * (1.0 / S.diag[P])
    inverse = 1.0 / S.diag
    _gauss_seidel(S, inverse, S.lower[2] * inverse, S.upper[2] * inverse, b, x, forward, np.empty(shape[2]))
    # the same sweep, its rows as a recurrence (pressure._gauss_seidel): equal to rounding; a Jacobi sweep is not
    np.testing.assert_allclose(x, expected, rtol=1e-12, atol=1e-12)
    jacobi = (b - np.array([_neighbour_sum(S, x0, P) for P in points]).reshape(shape)) * inverse
    assert not np.allclose(x, jacobi, rtol=1e-6)


@pytest.mark.parametrize("periodic", [False, True])
@pytest.mark.parametrize("ax", [0, 1, 2])
def test_cells_to_faces_is_the_mean_of_each_faces_two_cells(periodic: bool, ax: int) -> None:
    from cfdem_collapse.coupler.fluid import grid

    x = np.random.default_rng(13).standard_normal((4, 5, 6))
    shape = list(x.shape)
    shape[ax] += 0 if periodic else 1
    out = np.empty(shape)
    kernels.cells_to_faces(x, ax, periodic, out)
    assert np.array_equal(out, grid.to_faces(x, ax, periodic))


@pytest.mark.parametrize("periodic", [False, True])
@pytest.mark.parametrize("ax", [0, 1, 2])
def test_differences_and_cv_faces_are_the_grids(periodic: bool, ax: int) -> None:
    """The compiled differences equal grid.difference_to_cells / _to_faces; a cell field on the CV faces of
    the component normal to ax is the cell field shifted by one (wrapped, or with the two ends untouched)."""
    from cfdem_collapse.coupler.fluid import grid

    rng = np.random.default_rng(14)
    cells = rng.standard_normal((4, 5, 6))
    faces = grid.to_faces(cells, ax, periodic) + rng.standard_normal(grid.to_faces(cells, ax, periodic).shape)
    out = np.empty(cells.shape)
    kernels.differences(faces, ax, periodic, True, out)
    assert np.array_equal(out, grid.difference_to_cells(faces, ax, periodic))
    out = np.empty(faces.shape)
    kernels.differences(cells, ax, periodic, False, out)
    assert np.array_equal(out, grid.difference_to_faces(cells, ax, periodic))
    shape = list(cells.shape)
    shape[ax] += 0 if periodic else 2
    cv = np.full(shape, 7.0)
    kernels.cells_to_cv_faces(cells, ax, periodic, cv)
    if periodic:
        assert np.array_equal(cv, np.roll(cells, 1, axis=ax))
    else:
        assert np.array_equal(np.moveaxis(cv, ax, 0)[1:-1], np.moveaxis(cells, ax, 0))
        assert (np.moveaxis(cv, ax, 0)[[0, -1]] == 7.0).all()
