"""The final deposit coloured by where each grain started (J19 Fig. 5).

J19 colours the initial column "as annular zones to highlight the different
types of motion of the top-right corner": an inner circle (light gray), a
middle ring (gray) and the corner (red), around the column's foot at the
wall (x = 0, top of the base layer). The paper draws the zones in the inset
of its Fig. 5(a) but gives no radii; here they are arcs of the normalised
radius rho = sqrt((x / l_i)^2 + (y / h_i)^2) (y from the top of the base
layer), with the radii chosen so that the three zones have equal areas of
the initial column: pi rho_1^2 / 4 = 1/3 and pi rho_2^2 / 4 = 2/3. With
rho_2 = 0.92 < 1 the ring stays inside the column for any aspect ratio, and
the corner zone is the top-right corner J19 highlights.

Each grain keeps its zone by its id: the zones are computed on the first
dump frame (the release) and carried to the last one through the dumped
`id` column (`dump custom ... id`, sorted by id in the rendered scripts).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path

import numpy as np

from cfdem_collapse.analysis import views
from cfdem_collapse.analysis.series import grains
from cfdem_collapse.output.dumps import Frame
from cfdem_collapse.scene.definition import Scene

__all__ = ["ZONE_COLOUR", "ZONE_RADII", "Deposit", "Zone", "area_fractions", "deposit", "draw", "zone_of"]

#: Normalised radii rho_1, rho_2 of the zone boundaries: three zones of equal area (see the module docstring).
ZONE_RADII = (math.sqrt(4.0 / (3.0 * math.pi)), math.sqrt(8.0 / (3.0 * math.pi)))


class Zone(IntEnum):
    """Where a grain started in the initial column (J19 Fig. 5(a), inset)."""

    INNER = 0
    RING = 1
    CORNER = 2


#: J19 Fig. 5's colours: light gray, gray, red (RGB, 0-255).
ZONE_COLOUR = {Zone.INNER: (211, 211, 211), Zone.RING: (105, 105, 105), Zone.CORNER: (214, 39, 40)}


def zone_of(x: np.ndarray, y: np.ndarray, scene: Scene) -> np.ndarray:
    """Zone (Zone values) of grain centres (x, y) (m, box coordinates); rho's y is taken from the base layer's top."""
    rho = np.hypot(x / scene.l_i, (y - scene.particles.d_b * scene.d_p) / scene.h_i)
    return np.searchsorted(np.asarray(ZONE_RADII), rho, side="right")


def area_fractions(radii: tuple[float, float] = ZONE_RADII) -> np.ndarray:
    """Area fraction of each zone in the initial column: pi rho_1^2/4, pi (rho_2^2 - rho_1^2)/4, 1 - pi rho_2^2/4.

    Quarter circles of the unit square (the column in normalised
    coordinates), valid for rho_2 <= 1.
    """
    if not 0 < radii[0] < radii[1] <= 1:
        raise ValueError(f"zone radii = {radii}: need 0 < rho_1 < rho_2 <= 1")
    inner, outer = (math.pi * r**2 / 4 for r in radii)
    return np.array([inner, outer - inner, 1.0 - outer])


def _ids(frame: Frame) -> np.ndarray:
    ids = frame["id"].astype(np.int64)
    if len(np.unique(ids)) != len(ids):
        raise ValueError(f"step {frame.step}: grain ids are not unique")
    return ids


@dataclass(frozen=True)
class Deposit:
    """First and last frames of the grains, and each grain's starting zone in both (same grain, same zone)."""

    initial: Frame
    final: Frame
    initial_zone: np.ndarray
    final_zone: np.ndarray


def deposit(frames: Iterable[Frame], scene: Scene) -> Deposit:
    """Zones of the first frame's grains, carried by id to the last frame's.

    A grain in the last frame that was not in the first (or the reverse) is
    an error naming the counts: the deposit would not be the column's.
    """
    stream = iter(frames)
    first = next(stream, None)
    if first is None:
        raise ValueError("no frames: the deposit needs a first and a last frame")
    last = (deque(stream, maxlen=1) or deque([first]))[0]  # one frame in memory at a time
    initial, final = grains(first), grains(last)
    start_ids, end_ids = _ids(initial), _ids(final)
    order = np.argsort(start_ids)
    position = np.searchsorted(start_ids[order], end_ids)
    found = position < len(start_ids)
    found[found] = start_ids[order][position[found]] == end_ids[found]
    if not found.all() or len(end_ids) != len(start_ids):
        raise ValueError(
            f"grains of the last frame (step {last.step}: {len(end_ids)}) are not those of the first "
            f"(step {first.step}: {len(start_ids)}); {int((~found).sum())} ids of the last are new"
        )
    start_zone = zone_of(initial["x"], initial["y"], scene)
    return Deposit(initial, final, start_zone, start_zone[order][position])


def draw(result: Deposit, scene: Scene, path: Path) -> Path:
    """Two panels: the initial column coloured by zone (J19 Fig. 5(a) inset) and the final deposit (Fig. 5)."""
    frames = (result.initial, result.final)
    view = views.View.fit(frames, scene)
    palette = np.array([ZONE_COLOUR[z] for z in Zone], dtype=np.uint8)
    share = np.bincount(result.initial_zone, minlength=len(Zone)) / len(result.initial_zone)
    legend = ", ".join(f"{z.name.lower()} {s:.0%}" for z, s in zip(Zone, share, strict=True))
    titles = (
        f"{scene.name} initial column by zone (light gray: inner circle, gray: middle ring, red: corner; {legend})",
        f"{scene.name} final deposit, grains coloured by their starting zone (J19 Fig. 5)",
    )
    plot = views.plotter(view, 2)
    for row, (frame, zone, title) in enumerate(
        zip(frames, (result.initial_zone, result.final_zone), titles, strict=True)
    ):
        plot.subplot(row, 0)
        views.look(plot, view)
        views.add_grains(plot, frame, {"colour": palette[zone]}, scalars="colour", rgb=True)
        plot.add_text(title, position="upper_left", font_size=14, color="black")
    path.parent.mkdir(parents=True, exist_ok=True)
    plot.screenshot(str(path))
    plot.close()
    return path
