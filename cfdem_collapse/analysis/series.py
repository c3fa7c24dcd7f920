"""From particle frames to the quantities of J19 sections 4.1-4.4.

- flow-depth profile h(x): local solid fraction on a grid of virtual cells
  (d_p/2 x d_p x W, averaged over 3 d_p in x), a cell is granular where it
  exceeds a threshold (J19 4.1);
- front position x_f: where the profile, scanned from the wall x = 0, first
  touches the bottom; particles beyond that gap (detached) are excluded (4.3);
- top height y_t: top of the granular column next to the wall x = 0 (4.3);
- partial kinetic energies E_kx^p, E_ky^p (eq. 24) and E_0 (eq. 26).

Heights are measured from the top of the base layer y = d_b (the rough floor
the column stands on), so that y_t = h_i at release.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from cfdem_collapse.errors import AnalysisError
from cfdem_collapse.output.dumps import Frame
from cfdem_collapse.scene.definition import Scene
from cfdem_collapse.scene.scaling import G

__all__ = [
    "FRONT_GAP",
    "GRAIN_TYPE",
    "PROFILE_DX",
    "PROFILE_DY",
    "PROFILE_WINDOW",
    "SERIES_COLUMNS",
    "SOLID_FRACTION_THRESHOLD",
    "Profile",
    "grains",
    "kinetic_energies",
    "masses",
    "normalized",
    "potential_energy",
    "profile",
    "series",
]

#: LIGGGHTS type of the mobile grains; type 2 is the immobile base layer.
GRAIN_TYPE = 1
#: Solid fraction above which a virtual cell counts as granular (J19 4.1 gives
#: no number; 0.25 is below the flowing layer's ~0.4-0.5 and well above one
#: isolated grain in an averaging window, 0.035).
SOLID_FRACTION_THRESHOLD = 0.25
#: Virtual cells: DX x DY (in particle diameters) x the full width W; the solid
#: fraction is averaged over PROFILE_WINDOW neighbouring columns (3 d_p in x).
#: Half-diameter columns let the front move in half-grain steps.
PROFILE_DX = 0.5
PROFILE_DY = 1.0
PROFILE_WINDOW = 6
#: Columns without grains that the front may bridge (a gap of one grain
#: diameter is a hole in a thin tip, not a detachment).
FRONT_GAP = 2

SERIES_COLUMNS = ["t", "x_f", "y_t", "Ekx_p", "Eky_p", "E0", "n_p"]


@dataclass(frozen=True)
class Profile:
    """Flow-depth profile: bin left edges x (m) and depth h (m) above the base."""

    x: np.ndarray
    h: np.ndarray
    front: float
    top: float


def grains(frame: Frame) -> Frame:
    """The mobile grains of a frame (the base layer removed)."""
    return frame.select(frame["type"] == GRAIN_TYPE)


def masses(frame: Frame, rho_p: float) -> np.ndarray:
    """m_i = rho_p pi d_i^3 / 6 from the dumped radius."""
    return rho_p * 4.0 / 3.0 * math.pi * frame["radius"] ** 3


def kinetic_energies(frame: Frame, rho_p: float) -> tuple[float, float]:
    """Partial kinetic energies E_kx^p = 1/2 sum m u^2, E_ky^p = 1/2 sum m v^2 (J19 eq. 24)."""
    m = masses(frame, rho_p)
    return 0.5 * float(np.sum(m * frame["vx"] ** 2)), 0.5 * float(np.sum(m * frame["vy"] ** 2))


def potential_energy(frame: Frame, rho_p: float, y_base: float, g: float = G) -> float:
    """E_0 = sum m_i g h_ci (J19 eq. 26), h_ci measured from the top of the base layer."""
    return float(np.sum(masses(frame, rho_p) * g * (frame["y"] - y_base)))


def profile(frame: Frame, scene: Scene) -> Profile:
    """Flow-depth profile, front position and top height of one frame of grains.

    Solid volume is binned by particle centre on DX x DY cells over the full
    width W, and averaged over PROFILE_WINDOW neighbouring columns in x (a
    virtual cell of 3 d_p x d_p x W holds ~17 grains at rest, enough for a
    stable threshold; next to a wall, over the columns inside the box). h(x)
    is the top of the dense cells connected to the bottom; the front is the
    furthest grain edge x + r of the run of touching columns that starts at
    the wall (gaps of FRONT_GAP columns bridged).
    """
    d = scene.d_p
    length, height, width = scene.size
    y_base = scene.particles.d_b * d
    dx, dy = PROFILE_DX * d, PROFILE_DY * d
    nx = math.ceil(length / dx)
    ny = math.ceil((height - y_base) / dy)
    x, y, r = frame["x"], frame["y"] - y_base, frame["radius"]
    ix = np.clip((x / dx).astype(int), 0, nx - 1)
    iy = np.clip((y / dy).astype(int), 0, ny - 1)
    solid = np.zeros((nx, ny))
    np.add.at(solid, (ix, iy), 4.0 / 3.0 * math.pi * r**3)
    kernel = np.ones(PROFILE_WINDOW) / PROFILE_WINDOW
    smoothed = np.apply_along_axis(np.convolve, 0, solid, kernel, mode="same")
    # the window's share inside the box: next to the walls it averages over the columns it has (the
    # zero padding outside would halve the wall column's solid fraction and cut the column there)
    smoothed /= np.convolve(np.ones(nx), kernel, mode="same")[:, None]
    dense = smoothed / (dx * dy * width) >= SOLID_FRACTION_THRESHOLD
    n_dense = np.cumprod(dense, axis=1).sum(axis=1)  # dense cells connected to the bottom
    h = n_dense * dy
    # Front: the run of touching columns from the wall, bridging gaps of FRONT_GAP columns.
    touching = np.flatnonzero(n_dense > 0)
    run = 0
    for i in touching:
        if i > run + FRONT_GAP:
            break
        run = int(i) + 1
    in_run = (ix < run) & (iy < np.maximum(n_dense[ix], 1))
    front = float(np.max(x[in_run] + r[in_run])) if in_run.any() else 0.0
    at_wall = in_run & (x < d)  # the first grain diameter off the wall
    top = float(np.max(y[at_wall] + r[at_wall])) if at_wall.any() else 0.0
    return Profile(np.arange(nx) * dx, h, front, top)


def series(frames: Iterable[Frame], scene: Scene) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Time series (SERIES_COLUMNS, SI) and long-format profiles (t, x, h) of a run.

    Time is counted from the first frame (the release); E_0 is that frame's
    potential energy.
    """
    rows, profiles = [], []
    y_base = scene.particles.d_b * scene.d_p
    first_step, e0 = None, math.nan
    for frame in map(grains, frames):
        if first_step is None:
            first_step = frame.step
            e0 = potential_energy(frame, scene.particles.rho_p, y_base)
        t = (frame.step - first_step) * scene.dt
        prof = profile(frame, scene)
        ekx, eky = kinetic_energies(frame, scene.particles.rho_p)
        rows.append((t, prof.front, prof.top, ekx, eky, e0, len(frame)))
        profiles.append(pd.DataFrame({"t": t, "x": prof.x, "h": prof.h}))
    if not rows:
        raise AnalysisError("no frames to analyse: the dumps hold no particle frame")
    return pd.DataFrame(rows, columns=SERIES_COLUMNS), pd.concat(profiles, ignore_index=True)


def normalized(table: pd.DataFrame, scene: Scene) -> pd.DataFrame:
    """Dimensionless series of J19 Figs. 7-8: t/t_regime, (x_f - l_i)/l_i, (y_t - h_i)/h_i, E/E_0."""
    return pd.DataFrame(
        {
            "t": table["t"] / scene.regime_time,
            "x_f": (table["x_f"] - scene.l_i) / scene.l_i,
            "y_t": (table["y_t"] - scene.h_i) / scene.h_i,
            "Ekx_p": table["Ekx_p"] / table["E0"],
            "Eky_p": table["Eky_p"] / table["E0"],
        }
    )
