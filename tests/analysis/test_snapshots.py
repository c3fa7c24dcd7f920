"""J19 Fig. 3 snapshots: frame selection and the picture on the session's dry LIGGGHTS run, and the fluid
mid-plane and its arrows on real pimpleFoam output (a lid-driven cavity on a rendered IM mesh) with real
LIGGGHTS dumps written at the CFD write times, as a coupled run writes them.

No X server is used: the tests run with DISPLAY removed, and VTK must not try X.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest

from cfdem_collapse.analysis import snapshots
from cfdem_collapse.analysis.views import TITLE_HEIGHT
from cfdem_collapse.case.paths import DUMP_DIR
from cfdem_collapse.case.render import render_case
from cfdem_collapse.output import foam_fields
from cfdem_collapse.output.dumps import read_frames
from cfdem_collapse.scene.definition import Scene
from cfdem_collapse.scene.presets import preset
from tests.analysis.images import count, is_blank, panels, read_png
from tests.output.test_foam_fields import LID, pimple_case, resting_grain_dumps

pytestmark = pytest.mark.solver

#: Cavity: one CFD step per DEM_PER_CFD DEM steps, written every step; a dump frame at each write.
DEM_PER_CFD, CFD_STEPS = 2500, 28


@pytest.fixture(autouse=True)
def no_display(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)


# --- the dry run ----------------------------------------------------------------


def test_nearest_frame_is_picked(dry_collapse: Path) -> None:
    scene = Scene.load(dry_collapse / "scene.toml")
    frames = list(read_frames(dry_collapse / DUMP_DIR))
    times = np.array([(f.step - frames[0].step) * scene.dt for f in frames])
    interval = times[1] - times[0]
    instants = [r * scene.regime_time for r in snapshots.FIG3_INSTANTS[scene.regime]]
    asked = [*instants, 10 * times[-1]]
    picked = snapshots.pick_frames(iter(frames), asked, scene.dt)
    assert [p.instant for p in picked] == asked
    for p in picked[: len(instants)]:
        assert p.time == times[np.argmin(np.abs(times - p.instant))]
        assert abs(p.time - p.instant) <= interval / 2 * (1 + 1e-9)
        assert p.frame.step == frames[int(np.argmin(np.abs(times - p.time)))].step
    assert picked[-1].frame.step == frames[-1].step  # past the end: the last frame
    # a tie goes to the earlier frame (in steps, dt = 1, so that the halfway instant is exact)
    halfway = (frames[3].step + frames[4].step) / 2 - frames[0].step
    (tie,) = snapshots.pick_frames(iter(frames), [halfway], 1.0)
    assert tie.frame.step == frames[3].step


def test_dry_snapshots_png_has_four_panels(dry_collapse: Path) -> None:
    image = read_png(dry_collapse / "figures" / "snapshots.png")
    strips = panels(image, len(snapshots.FIG3_INSTANTS[Scene.load(dry_collapse / "scene.toml").regime]), TITLE_HEIGHT)
    for strip in strips:
        assert not is_blank(strip)
    # the grains move between the instants: no two panels alike
    assert all(np.abs(a - b).mean() > 0.01 for a, b in zip(strips, strips[1:], strict=False))


# --- fluid on the mid-plane -------------------------------------------------------


class CavityCase(NamedTuple):
    """The lid-driven pimpleFoam case with its dumped grains, and its scene."""

    case: Path
    scene: Scene


@pytest.fixture(scope="module")
def cavity(tmp_path_factory: pytest.TempPathFactory) -> CavityCase:
    """pimpleFoam under a lid on the IM preset's 15 x 8 x 5 mesh (binary, decomposed on 2 ranks and not
    reconstructed, as a parallel coupled run leaves it), and eight resting grains dumped by LIGGGHTS."""
    root = tmp_path_factory.mktemp("cavity")
    render_case(preset("inertial", "M", 6), root / "rendered")
    scene = Scene.load(root / "rendered" / "scene.toml")
    dt = DEM_PER_CFD * scene.dt
    case = pimple_case(
        root / "rendered", root / "case", write_format="binary", n_procs=2, dt=dt, n_steps=CFD_STEPS, write_every=1
    )
    resting_grain_dumps(case / DUMP_DIR, scene.dt, DEM_PER_CFD, DEM_PER_CFD * CFD_STEPS)
    return CavityCase(case, scene)


def test_mid_plane_is_the_middle_cell_layer(cavity: CavityCase) -> None:
    case, scene = cavity.case, cavity.scene
    shots = snapshots.snapshots(case, scene)
    assert len(shots) == 4 and all(s.fluid is not None for s in shots)
    cfd = foam_fields.cfd_dir(case)
    written = {t.time: t for t in foam_fields.foam_times(cfd)}
    nx, ny, nz = 15, 8, 5  # blockMesh order: x fastest, then y, then z
    middle = slice(nz // 2 * nx * ny, (nz // 2 + 1) * nx * ny)
    for shot in shots:
        plane = shot.fluid
        assert plane is not None
        assert plane.centres.shape == (nx * ny, 3)
        assert np.allclose(plane.centres[:, 2], scene.size[2] / 2, rtol=0, atol=1e-9)  # VTK: float32
        time = min(written, key=lambda t: abs(t - shot.picked.time))
        assert abs(time - shot.picked.time) < 1e-9  # frames and CFD writes coincide
        u = foam_fields.read_field(cfd, "U", written[time])
        assert np.array_equal(plane.velocity, u[middle])
        if time > 0:
            top = plane.velocity[-nx:, 0]  # the row under the lid
            assert (top > 0).all() and np.abs(plane.velocity).max() < LID
    # the cavity spins up under the lid: the arrows' scale is set by the last instant
    fastest = [np.hypot(s.fluid.velocity[:, 0], s.fluid.velocity[:, 1]).max() for s in shots if s.fluid is not None]
    assert np.all(np.diff(fastest) > 0) and snapshots.arrow_reference(shots) == fastest[-1]


def test_frame_without_cfd_time_gets_no_fluid(cavity: CavityCase) -> None:
    case, scene = cavity.case, cavity.scene
    t0, t1 = (t.time for t in foam_fields.foam_times(foam_fields.cfd_dir(case))[1:3])
    planes = snapshots.fluid_at(case, scene, [t0, (t0 + t1) / 2])
    assert planes[0] is not None and planes[1] is None


def test_a_last_cfd_time_cut_while_written_gets_no_fluid(cavity: CavityCase, tmp_path: Path) -> None:
    """A run killed while it wrote its last U (cfdemSolverPiso writes in place): the snapshot there has no fluid
    and the note says why; the times before keep theirs. Without on_torn the cut file is an error."""
    case = tmp_path / "cut"
    shutil.copytree(cavity.case, case)
    cfd = foam_fields.cfd_dir(case)
    written = foam_fields.foam_times(cfd, "U")
    u_file = (cfd / "processor0" if written[-1].decomposed else cfd) / written[-1].name / "U"
    u_file.write_bytes(u_file.read_bytes()[: u_file.stat().st_size // 2])
    times = [written[1].time, written[-1].time]
    notes: list[str] = []
    planes = snapshots.fluid_at(case, cavity.scene, times, notes.append)
    assert planes[0] is not None and planes[1] is None
    assert len(notes) == 1 and f"incomplete CFD time {written[-1].name}" in notes[0]
    with pytest.raises(foam_fields.FluidOutputError, match="incomplete"):
        snapshots.fluid_at(case, cavity.scene, times)


def test_arrows_are_drawn_without_x(cavity: CavityCase, tmp_path: Path, capfd: pytest.CaptureFixture) -> None:
    case, scene = cavity.case, cavity.scene
    shots = snapshots.snapshots(case, scene)
    with_fluid = read_png(snapshots.draw(shots, scene, tmp_path / "fluid.png"))
    dry = [snapshots.Snapshot(s.picked, None) for s in shots]
    without = read_png(snapshots.draw(dry, scene, tmp_path / "none.png"))
    assert "X server" not in capfd.readouterr().err
    black = (0.0, 0.0, 0.0)
    u_ref = snapshots.arrow_reference(shots)
    pairs = zip(panels(with_fluid, 4, TITLE_HEIGHT), panels(without, 4, TITLE_HEIGHT), strict=True)
    for shot, (a, b) in zip(shots, pairs, strict=True):
        assert not is_blank(a)
        assert shot.fluid is not None
        if np.abs(shot.fluid.velocity).max() > 0.3 * u_ref:  # arrows long enough to count
            assert count(a, black) > count(b, black) + 500
        else:
            assert count(a, black) >= count(b, black)
