"""Off-screen pyvista views of grains: the side view (x right, y up) of J19 Figs. 3 and 5.

pyvista is imported when a view is made, not with this module: the test
session that hosts libliggghts in-process must never load pyvista's VTK.
Without an X display (CI, a cluster node) VTK is pointed at its EGL render
window (``VTK_DEFAULT_OPENGL_WINDOW``), which needs only libEGL; otherwise VTK
first tries X and prints a warning before falling back to it.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from cfdem_collapse.output.dumps import Frame
from cfdem_collapse.scene.definition import Scene

if TYPE_CHECKING:
    import pyvista

__all__ = ["MARGIN", "MIN_LENGTH", "PANEL_WIDTH", "TITLE_HEIGHT", "View", "add_grains", "look", "plotter", "speed"]

#: Width of one panel of a figure (pixels); the height follows the view's aspect ratio.
PANEL_WIDTH = 1000
#: Window height added to each panel for its title (pixels).
TITLE_HEIGHT = 40
#: A view spans at least this many initial column lengths l_i (J19 Figs. 3 and 5 show about 3),
#: and MARGIN times the grains' farthest extent in x and in y.
MIN_LENGTH = 3.0
MARGIN = (1.1, 1.2)


@dataclass(frozen=True)
class View:
    """The rectangle [0, x_max] x [0, y_max] (m) of the x-y plane seen from +z in parallel projection."""

    x_max: float
    y_max: float

    @classmethod
    def fit(cls, frames: Iterable[Frame], scene: Scene) -> View:
        """The view of a scene's box holding every grain of `frames`, at least MIN_LENGTH l_i long."""
        frames = list(frames)
        x = max(float(np.max(f["x"] + f["radius"])) for f in frames)
        y = max(float(np.max(f["y"] + f["radius"])) for f in frames)
        length, height, _ = scene.size
        return cls(min(length, max(MIN_LENGTH * scene.l_i, MARGIN[0] * x)), min(height, MARGIN[1] * y))

    def panel_size(self) -> tuple[int, int]:
        """(width, height) in pixels of one panel showing this view."""
        return PANEL_WIDTH, round(PANEL_WIDTH * self.y_max / self.x_max) + TITLE_HEIGHT


def plotter(view: View, rows: int) -> pyvista.Plotter:
    """An off-screen plotter of `rows` panels stacked vertically, each showing `view`."""
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista

    width, height = view.panel_size()
    plot = pyvista.Plotter(off_screen=True, shape=(rows, 1), window_size=[width, height * rows], border=False)
    plot.set_background("white")
    return plot


def look(plot: pyvista.Plotter, view: View) -> None:
    """Point the active panel's camera at `view`: from +z, y up, parallel projection.

    The rectangle fills the panel's width and sits at its bottom, leaving
    TITLE_HEIGHT pixels above it for the title.
    """
    _, height = view.panel_size()
    half_height = view.y_max * height / (height - TITLE_HEIGHT) / 2  # world units per half panel height
    centre = (view.x_max / 2, half_height)
    plot.camera.focal_point = (*centre, 0.0)
    plot.camera.position = (*centre, 10.0 * view.x_max)
    plot.camera.up = (0.0, 1.0, 0.0)
    plot.camera.parallel_projection = True
    plot.camera.parallel_scale = half_height
    plot.camera.clipping_range = (1e-3 * view.x_max, 20.0 * view.x_max)


def add_grains(
    plot: pyvista.Plotter, frame: Frame, point_data: dict[str, np.ndarray] | None = None, **style: Any
) -> pyvista.Actor:
    """Draw the grains of a frame as spheres of their dumped radii in the active panel.

    Sphere impostors (VTK's point-Gaussian mapper, radius = the per-grain
    `radius` array in metres), not tessellated glyphs: on a software OpenGL
    (EGL on llvmpipe) four panels of 1600 grains render in a third of the
    time. `point_data` arrays (one value or row per grain) and `style`
    (scalars, cmap, clim, rgb, color, ...) are passed to add_mesh.
    """
    import pyvista

    cloud = pyvista.PolyData(np.column_stack([frame["x"], frame["y"], frame["z"]]))
    cloud["radius"] = frame["radius"]
    for name, values in (point_data or {}).items():
        cloud[name] = values
    actor = plot.add_mesh(cloud, style="points_gaussian", render_points_as_spheres=True, emissive=False, **style)
    actor.mapper.scale_array = "radius"
    actor.mapper.scale_factor = 1.0
    return actor


def speed(frame: Frame) -> np.ndarray:
    """Grain speed |u_p| = sqrt(vx^2 + vy^2 + vz^2) (m/s)."""
    return np.sqrt(frame["vx"] ** 2 + frame["vy"] ** 2 + frame["vz"] ** 2)
