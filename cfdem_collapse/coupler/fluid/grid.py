"""Operators of the staggered (MAC) grid, as NumPy array functions along one axis.

Cell quantities (p, eps, Ksl, Us) sit at cell centres; component c of U on the faces normal to c.
Along an axis of n cells a cell-like array has n points; a face-like one n + 1 (n if the axis is
periodic, face i lying between cells i - 1 and i). Interpolation is linear with zero gradient at
non-periodic ends (``interpolationSchemes linear`` of cfdemSolverPiso's tutorials' fvSchemes).
They set up the face velocities from a cell field and are the NumPy statement of the coupling fields
(U at cell centres, grad p, div tau) that `cell_fields` compiles; the PISO step runs on `kernels`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["difference_to_cells", "difference_to_faces", "end_slab", "face_shapes", "to_cells", "to_faces"]


def _along(x: np.ndarray, ax: int) -> np.ndarray:
    return np.moveaxis(x, ax, 0)


def to_faces(x: np.ndarray, ax: int, periodic: bool) -> np.ndarray:
    """Cell-like -> face-like along ax: mean of the two neighbours; the end value at non-periodic ends."""
    y = _along(x, ax)
    if periodic:
        z = 0.5 * (y + np.roll(y, 1, axis=0))
    else:
        z = np.concatenate([y[:1], 0.5 * (y[1:] + y[:-1]), y[-1:]], axis=0)
    return np.moveaxis(z, 0, ax)


def to_cells(x: np.ndarray, ax: int, periodic: bool) -> np.ndarray:
    """Face-like -> cell-like along ax: mean of the two faces of each cell."""
    y = _along(x, ax)
    z = 0.5 * (y + np.roll(y, -1, axis=0)) if periodic else 0.5 * (y[1:] + y[:-1])
    return np.moveaxis(z, 0, ax)


def difference_to_faces(x: np.ndarray, ax: int, periodic: bool) -> np.ndarray:
    """Cell-like -> face-like differences (right minus left); 0 on non-periodic end faces."""
    y = _along(x, ax)
    if periodic:
        z = y - np.roll(y, 1, axis=0)
    else:
        zero = np.zeros_like(y[:1])
        z = np.concatenate([zero, y[1:] - y[:-1], zero], axis=0)
    return np.moveaxis(z, 0, ax)


def difference_to_cells(x: np.ndarray, ax: int, periodic: bool) -> np.ndarray:
    """Face-like -> cell-like differences (right face minus left face)."""
    y = _along(x, ax)
    z = np.roll(y, -1, axis=0) - y if periodic else y[1:] - y[:-1]
    return np.moveaxis(z, 0, ax)


def end_slab(ndim: int, length: int, ax: int, side: int, inset: int = 0) -> tuple:
    """Index tuple of slab `inset` from the first (side 0) or the last (side 1) along ax."""
    idx: list = [slice(None)] * ndim
    idx[ax] = inset if side == 0 else length - 1 - inset
    return tuple(idx)


def face_shapes(shape: tuple[int, int, int], periodic: tuple[bool, bool, bool]) -> list[tuple[int, int, int]]:
    """Shape of the face grid of each velocity component (face-like along its own axis)."""
    return [
        tuple(shape[e] + (1 if e == c and not periodic[c] else 0) for e in range(3))  # type: ignore[misc]
        for c in range(3)
    ]
