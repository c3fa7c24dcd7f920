"""Off-screen pyvista views of grains: the side view (x right, y up) of J19 Figs. 3 and 5.

pyvista is imported when a view is made, not with this module: the test
session that hosts libliggghts in-process must never load pyvista's VTK.
Without an X display (CI, a cluster node) VTK is pointed at its EGL render
window (``VTK_DEFAULT_OPENGL_WINDOW``), which needs only libEGL; otherwise VTK
first tries X and prints a warning before falling back to it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from cfdem_collapse.output.dumps import Frame

if TYPE_CHECKING:
    import pyvista

#: Width of one panel of a figure (pixels); the height follows the view's aspect ratio.
PANEL_WIDTH = 1400
#: Sphere tessellation of a grain glyph (enough for a smooth outline at ~10 px per grain).
SPHERE_RESOLUTION = 12
#: Window height added to each panel for its title (pixels).
TITLE_HEIGHT = 40


@dataclass(frozen=True)
class View:
    """The rectangle [0, x_max] x [0, y_max] (m) of the x-y plane seen from +z in parallel projection."""

    x_max: float
    y_max: float

    def panel_size(self) -> tuple[int, int]:
        """(width, height) in pixels of one panel showing this view."""
        return PANEL_WIDTH, round(PANEL_WIDTH * self.y_max / self.x_max) + TITLE_HEIGHT


def plotter(view: View, rows: int) -> pyvista.Plotter:
    """An off-screen plotter of `rows` panels stacked vertically, each showing `view`."""
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista

    width, height = view.panel_size()
    plot = pyvista.Plotter(off_screen=True, shape=(rows, 1), window_size=(width, height * rows), border=False)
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
    plot.enable_parallel_projection()
    plot.camera.parallel_scale = half_height
    plot.camera.clipping_range = (1e-3 * view.x_max, 20.0 * view.x_max)


def grain_glyphs(frame: Frame, point_data: dict[str, np.ndarray] | None = None) -> pyvista.PolyData:
    """Spheres of the dumped radii at the grains' centres, carrying `point_data` (one value or row per grain)."""
    import pyvista

    cloud = pyvista.PolyData(np.column_stack([frame["x"], frame["y"], frame["z"]]))
    cloud["radius"] = frame["radius"]
    for name, values in (point_data or {}).items():
        cloud[name] = values
    sphere = pyvista.Sphere(radius=1.0, theta_resolution=SPHERE_RESOLUTION, phi_resolution=SPHERE_RESOLUTION)
    return cloud.glyph(geom=sphere, scale="radius", orient=False)


def speed(frame: Frame) -> np.ndarray:
    """Grain speed |u_p| = sqrt(vx^2 + vy^2 + vz^2) (m/s)."""
    return np.sqrt(frame["vx"] ** 2 + frame["vy"] ** 2 + frame["vz"] ** 2)
