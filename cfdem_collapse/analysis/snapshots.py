"""Snapshots in the style of J19 Fig. 3: grains coloured by speed, fluid velocity arrows on the mid-plane.

The instants are J19 Fig. 3's, in units of the scene's regime time (t_F, t_I
or t_V, J19 eqs. 10-12): initial, fast collapse (peak E_ky^p), fast spread
(peak E_kx^p) and final state of the medium-size cases. Each instant shows
the dump frame nearest to it (time counted from the first frame, the
release, as in the series). Where the case has CFD output at that frame's
time, the fluid velocity (u_f, v_f) of the cell layer through the mid-plane
z = W/2 (J19: "a central slice of the fluid") is drawn as arrows in front of
the grains; all panels share one colour scale and one arrow scale.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cfdem_collapse.analysis import views
from cfdem_collapse.analysis.series import GRAIN_TYPE, grains
from cfdem_collapse.case.paths import CasePaths
from cfdem_collapse.errors import FluidOutputError
from cfdem_collapse.output.dumps import Frame, read_frames
from cfdem_collapse.output.foam_fields import (
    TIME_MATCH_FRACTION,
    VELOCITY,
    cfd_dir,
    foam_times,
    has_fluid_output,
    match_times,
    read_field,
)
from cfdem_collapse.scene.definition import Scene
from cfdem_collapse.scene.scaling import Regime

if TYPE_CHECKING:
    import pyvista

__all__ = [
    "ARROW_CELLS",
    "ARROW_CUTOFF",
    "BASE_COLOUR",
    "COLOUR_MAP",
    "FIG3_INSTANTS",
    "TIME_SCALE_NAME",
    "MidPlane",
    "Picked",
    "Snapshot",
    "arrow_reference",
    "cell_centres",
    "draw",
    "fluid_at",
    "mid_plane",
    "pick_frames",
    "snapshots",
]

#: Instants of J19 Fig. 3 in units of the regime time: (a-d) FM, (e-h) IM, (i-l) VM.
FIG3_INSTANTS = {
    Regime.FREE_FALL: (0.2, 1.0, 1.8, 5.0),
    Regime.INERTIAL: (0.1, 0.5, 0.8, 2.0),
    Regime.VISCOUS: (0.02, 0.1, 0.18, 0.6),
}
TIME_SCALE_NAME = {Regime.FREE_FALL: "t_F", Regime.INERTIAL: "t_I", Regime.VISCOUS: "t_V"}
#: The fastest fluid cell's arrow is this many CFD cells long.
ARROW_CELLS = 1.5
#: Cells slower than this fraction of the fastest get no arrow (a zero-length glyph has no direction).
ARROW_CUTOFF = 0.02
COLOUR_MAP = "viridis"
BASE_COLOUR = "#b0b0b0"


@dataclass(frozen=True)
class Picked:
    """A frame picked for an instant: the instant asked for and the frame's own time (both s from the release)."""

    instant: float
    time: float
    frame: Frame


def pick_frames(frames: Iterable[Frame], instants: Sequence[float], dt: float) -> list[Picked]:
    """The frame nearest each instant, t = (step - first step) dt; on a tie the earlier frame.

    One pass over the frames, holding one frame per instant: the dumps of a
    long run are never all in memory.
    """
    best: list[Picked | None] = [None] * len(instants)
    first_step = None
    for frame in frames:
        first_step = frame.step if first_step is None else first_step
        t = (frame.step - first_step) * dt
        for i, instant in enumerate(instants):
            current = best[i]
            if current is None or abs(t - instant) < abs(current.time - instant):
                best[i] = Picked(instant, t, frame)
    if first_step is None:
        raise ValueError("no frames to pick from")
    return [p for p in best if p is not None]


@dataclass(frozen=True)
class MidPlane:
    """The CFD cells whose centres lie on the mid-plane z = W/2 (or the layer nearest it): centres and U (m/s)."""

    centres: np.ndarray  # (n, 3)
    velocity: np.ndarray  # (n, 3)


def cell_centres(cfd: Path) -> np.ndarray:
    """Cell centres (m) of an OpenFOAM case's mesh, in OpenFOAM's cell order.

    Read by VTK's OpenFOAM reader (pointed at system/controlDict, so that no
    .foam file is added to a finished case), internal mesh only and no fields.
    """
    import pyvista

    reader = pyvista.OpenFOAMReader(str(cfd / "system" / "controlDict"))
    reader.disable_all_cell_arrays()
    reader.disable_all_point_arrays()
    reader.disable_all_patch_arrays()
    reader.enable_patch_array("internalMesh")
    mesh = reader.read()["internalMesh"]
    if not isinstance(mesh, pyvista.DataSet):
        raise FluidOutputError(f"{cfd}: VTK's OpenFOAM reader found no internal mesh")
    return np.asarray(mesh.cell_centers().points, dtype=np.float64)


def mid_plane(centres: np.ndarray, velocity: np.ndarray, width: float) -> MidPlane:
    """The layer of cells nearest z = W/2: its own centre plane for an odd cell count in z."""
    distance = np.abs(centres[:, 2] - width / 2)
    layer = distance <= distance.min() + 1e-6 * width
    return MidPlane(centres[layer], velocity[layer])


def fluid_at(
    case: Path, scene: Scene, times: Sequence[float], on_torn: Callable[[str], None] | None = None
) -> list[MidPlane | None]:
    """Mid-plane fluid velocity at each time: from the CFD time within TIME_MATCH_FRACTION DEM steps, else None.

    With `on_torn`, the last CFD time's U cut while it was written (a run killed, or still running, then) gives
    None and `on_torn` hears why (`foam_fields.time_fields`); without it, it is an error."""
    if scene.fluid is None or not has_fluid_output(case):
        return [None] * len(times)
    cfd = cfd_dir(case)
    written = foam_times(cfd, VELOCITY)
    index = match_times(np.asarray(times), np.array([t.time for t in written]), TIME_MATCH_FRACTION * scene.dt)
    centres = cell_centres(cfd)
    planes: list[MidPlane | None] = []
    for i in index:
        try:
            planes.append(None if i < 0 else mid_plane(centres, read_field(cfd, VELOCITY, written[i]), scene.size[2]))
        except FluidOutputError as error:
            if on_torn is None or i != len(written) - 1:
                raise
            on_torn(f"the snapshots skipped the incomplete CFD time {written[i].name}: {error}")
            planes.append(None)
    return planes


@dataclass(frozen=True)
class Snapshot:
    """What one panel shows: the picked frame (grains and base), and the fluid mid-plane if there is one."""

    picked: Picked
    fluid: MidPlane | None

    @property
    def grains(self) -> Frame:
        return grains(self.picked.frame)

    @property
    def base(self) -> Frame:
        frame = self.picked.frame
        return frame.select(frame["type"] != GRAIN_TYPE)


def snapshots(
    case: Path, scene: Scene, instants: Sequence[float] | None = None, on_torn: Callable[[str], None] | None = None
) -> list[Snapshot]:
    """Snapshots of a case at `instants` (in units of the regime time; default J19 Fig. 3's for its regime);
    `on_torn`: see read_frames."""
    ratios = FIG3_INSTANTS[scene.regime] if instants is None else instants
    frames = read_frames(CasePaths(case).dumps, on_torn=on_torn)
    picked = pick_frames(frames, [r * scene.regime_time for r in ratios], scene.dt)
    fluid = fluid_at(case, scene, [p.time for p in picked], on_torn)
    return [Snapshot(p, f) for p, f in zip(picked, fluid, strict=True)]


def arrow_reference(shots: Sequence[Snapshot]) -> float:
    """Largest in-plane fluid speed sqrt(u_f^2 + v_f^2) over the snapshots' mid-planes (0 without fluid)."""
    speeds = [np.hypot(s.fluid.velocity[:, 0], s.fluid.velocity[:, 1]).max() for s in shots if s.fluid is not None]
    return float(max(speeds, default=0.0))


def draw(shots: Sequence[Snapshot], scene: Scene, path: Path) -> Path:
    """One PNG, a panel per snapshot stacked top to bottom, as a row of J19 Fig. 3."""
    if not shots:
        raise ValueError("no snapshots to draw")
    view = views.View.fit((s.grains for s in shots), scene)
    speed_max = max(float(views.speed(s.grains).max()) for s in shots)
    clim = (0.0, speed_max if speed_max > 0 else 1.0)
    u_ref = arrow_reference(shots)
    cell = scene.numerics.cell_size * scene.d_p
    unit, width = TIME_SCALE_NAME[scene.regime], scene.size[2]
    plot = views.plotter(view, len(shots))
    for row, shot in enumerate(shots):
        plot.subplot(row, 0)
        views.look(plot, view)
        g = shot.grains
        views.add_grains(
            plot,
            g,
            {"speed": views.speed(g)},
            scalars="speed",
            cmap=COLOUR_MAP,
            clim=clim,
            scalar_bar_args={
                "title": "|u_p| (m/s)",
                "vertical": True,
                "position_x": 0.93,
                "position_y": 0.15,
                "height": 0.6,
                "width": 0.03,
                "color": "black",
                "fmt": "%.2g",
            },
        )
        if len(shot.base):
            views.add_grains(plot, shot.base, color=BASE_COLOUR)
        note = "no CFD output at this time" if scene.fluid is not None else "dry (DEM only)"
        if shot.fluid is not None and u_ref > 0:
            arrows = _arrows(shot.fluid, width + 2 * scene.d_p, u_ref, ARROW_CELLS * cell)
            if arrows is not None:
                plot.add_mesh(arrows, color="black")
            note = f"fluid at z = W/2: arrow of {ARROW_CELLS:g} cells = {u_ref:.2g} m/s"
        ratio = shot.picked.time / scene.regime_time
        target = shot.picked.instant / scene.regime_time
        plot.add_text(
            f"{scene.name}  t/{unit} = {ratio:.3g} (J19 Fig. 3: {target:.3g}), t = {shot.picked.time:.3g} s;  {note}",
            position="upper_left",
            font_size=14,
            color="black",
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    plot.screenshot(str(path))
    plot.close()
    return path


def _arrows(plane: MidPlane, z: float, u_ref: float, length: float) -> pyvista.PolyData | None:
    """Arrow glyphs of the in-plane velocity (u_f, v_f) at height z in front of the grains (None if all are still)."""
    import pyvista

    u = plane.velocity.copy()
    u[:, 2] = 0.0
    magnitude = np.hypot(u[:, 0], u[:, 1])
    keep = magnitude > ARROW_CUTOFF * u_ref
    if not keep.any():
        return None
    points = plane.centres[keep].copy()
    points[:, 2] = z
    cloud = pyvista.PolyData(points)
    cloud["u"] = u[keep]
    cloud["magnitude"] = magnitude[keep]
    return cloud.glyph(
        orient="u",
        scale="magnitude",
        factor=length / u_ref,
        geom=pyvista.Arrow(tip_length=0.3, tip_radius=0.08, shaft_radius=0.025),
    )
