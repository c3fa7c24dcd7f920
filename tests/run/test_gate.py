"""column.gate_speed: the gate lifted at the release instead of removed at once, on the real LIGGGHTS."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from cfdem_collapse.analysis.series import grains
from cfdem_collapse.case.paths import DUMP_DIR, GATE_MESH, PACKING, RESTART_DIR, CasePaths, from_dem, output_step
from cfdem_collapse.case.render import dem_plan, render_case
from cfdem_collapse.cli import app
from cfdem_collapse.errors import SceneError
from cfdem_collapse.output.dumps import Frame, read_frames
from cfdem_collapse.scene import presets
from cfdem_collapse.scene.definition import Scene
from cfdem_collapse.study.members import apply_overrides

pytestmark = pytest.mark.solver

#: The lift's speed in sqrt(g h_i): the gate clears the column in ~5 free-fall times sqrt(h_i / g).
SPEED = 0.25


def _scene(gate_speed: float | None) -> Scene:
    """FM at h_i = l_i = 6 d_p, 100x softer grains (a 10x longer step), released for 0.25 s (past the lift)."""
    fields = {"particles.youngs_modulus": 2.5e6, "numerics.end_time": 0.25, "numerics.n_frames": 26,
              "column.gate_speed": gate_speed}  # fmt: skip
    return apply_overrides(presets.preset("free-fall", "M", 6), fields).replace(name="gate")


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(removed at once, lifted): the same packing released both ways."""
    folder = tmp_path_factory.mktemp("gate")
    at_once, lifted = folder / "at_once", folder / "lifted"
    scene_file = folder / "at_once.toml"
    scene_file.write_text(_scene(None).to_toml())
    result = CliRunner().invoke(app, ["run", "--scene", str(scene_file), "--out", str(at_once)])
    assert result.exit_code == 0, result.output
    render_case(_scene(SPEED), lifted)
    (lifted / PACKING).parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(at_once / PACKING, lifted / PACKING)
    result = CliRunner().invoke(app, ["run", str(lifted)])
    assert result.exit_code == 0, result.output
    return at_once, lifted


def _lower_edge(scene: Scene, step: int) -> float:
    """Height of the lifted gate's lower edge at a release step while it rises (where it stops afterwards)."""
    plan = dem_plan(scene)
    assert plan.gate_speed is not None and plan.gate_lift_steps is not None
    return plan.gate_speed * min(step, plan.gate_lift_steps) * plan.dt


def _beyond_gate_above_its_edge(frame: Frame, scene: Scene) -> int:
    """Grains past x = l_i whose bottom lies above the gate's lower edge at the frame's step (none while it holds)."""
    g = grains(frame)
    past = g["x"] > scene.l_i
    return int(np.sum(past & (g["y"] - g["radius"] > _lower_edge(scene, frame.step))))


def _front(frame: Frame) -> float:
    return float(grains(frame)["x"].max())


def test_a_lifted_gate_lets_the_column_out_beneath_it_and_holds_it_back(runs: tuple[Path, Path]) -> None:
    """While the gate rises no grain passes it above its lower edge, grains do pass beneath it, and the column
    runs out later than one whose gate is removed at once; once lifted and removed, the column collapses."""
    at_once, lifted = runs
    scene = _scene(SPEED)
    plan = dem_plan(scene)
    assert (lifted / GATE_MESH).exists() and not (at_once / GATE_MESH).exists()
    script = (lifted / "DEM/in.liggghts_run").read_text()
    assert f'"run {plan.gate_lift_steps} upto" "unfix gate_move" "unfix gate" "unfix gate_mesh"' in script
    assert "gate" not in (at_once / "DEM/in.liggghts_run").read_text().split("no gate")[1]
    frames, reference = list(read_frames(lifted / DUMP_DIR)), list(read_frames(at_once / DUMP_DIR))
    during = [f for f in frames if 0 < f.step < plan.gate_lift_steps]
    assert len(during) >= 5
    assert [_beyond_gate_above_its_edge(f, scene) for f in during] == [0] * len(during)
    assert any(_front(f) > scene.l_i + scene.particles.d_p for f in during)  # out beneath the edge
    half = during[len(during) // 2]
    same_time = next(f for f in reference if f.step == half.step)
    assert _front(half) < _front(same_time) - 2 * scene.particles.d_p
    assert _front(frames[-1]) > scene.l_i + 3 * scene.particles.d_p


def test_a_run_resumed_while_the_gate_rises_starts_it_where_it_was(runs: tuple[Path, Path], tmp_path: Path) -> None:
    """LIGGGHTS resumed from a restart written during the lift puts the gate at its height at that step: the frames
    that follow hold no grain past it above its edge, and as many grains have passed it as in the uninterrupted run,
    whose mean position the resumed one keeps."""
    _, lifted = runs
    scene = _scene(SPEED)
    plan = dem_plan(scene)
    assert plan.gate_lift_steps is not None
    restarts = [p for p in CasePaths(lifted).restarts() if 0 < output_step(p) < 0.6 * plan.gate_lift_steps]
    assert restarts, "no restart during the lift"
    restart = restarts[-1]
    copy = tmp_path / "resumed"
    shutil.copytree(lifted / "DEM", copy, ignore=shutil.ignore_patterns("dumps", "restart"))
    start = Path(from_dem(RESTART_DIR)) / restart.name
    (copy / start.parent).mkdir(parents=True)
    shutil.copy(restart, copy / start)
    argv = ["liggghts", "-in", "in.liggghts_run", "-var", "restart_file", str(start)]
    run = subprocess.run(argv, cwd=copy, capture_output=True, text=True)
    assert run.returncode == 0, run.stdout[-2000:]
    resumed = {f.step: f for f in read_frames(copy / from_dem(DUMP_DIR))}
    original = {f.step: f for f in read_frames(lifted / DUMP_DIR)}
    during = [s for s in sorted(resumed) if output_step(restart) < s < plan.gate_lift_steps]
    assert len(during) >= 3
    assert [_beyond_gate_above_its_edge(resumed[s], scene) for s in during] == [0] * len(during)
    # the grains' paths part chaotically (a restart is not bit for bit), the column's outflow does not
    for s in during:
        out, out_resumed = (int(np.sum(grains(f)["x"] > scene.l_i)) for f in (original[s], resumed[s]))
        assert abs(out_resumed - out) <= 3 + 0.05 * out, (s, out, out_resumed)
        mean_x, mean_x_resumed = (float(grains(f)["x"].mean()) for f in (original[s], resumed[s]))
        assert abs(mean_x_resumed - mean_x) < 0.05 * scene.particles.d_p, (s, mean_x, mean_x_resumed)


#: LIGGGHTS reading a case's gate into its box, nothing else: the materials a mesh wall needs, one step.
IMPORT = """units si
atom_style granular
atom_modify map array sort 0 0.0
boundary f f p
newton off
communicate single vel yes
region domain block 0.0 {L} 0.0 {H} 0.0 {W} units box
create_box 1 domain
fix m1 all property/global youngsModulus peratomtype 2.5e7
fix m2 all property/global poissonsRatio peratomtype 0.3
fix m3 all property/global coefficientRestitution peratomtypepair 1 0.5
fix m4 all property/global coefficientFriction peratomtypepair 1 0.5
pair_style gran model hertz tangential history
pair_coeff * *
timestep 1e-6
fix gate_mesh all mesh/surface file {gate} type 1
fix gate all wall/gran model hertz tangential history mesh n_meshes 1 meshes gate_mesh
run 1
"""


@pytest.mark.parametrize("resolution", [20, 50])
def test_liggghts_imports_the_gate_of_a_tall_column(resolution: int, tmp_path: Path) -> None:
    """The plate is a grid of small squares: LIGGGHTS 3.8 fails ("assertion failed") to import a plate of two
    triangles taller than ~1.8 periodic widths, the gate of a 20 d_p column in the presets' 10 d_p width."""
    scene = presets.preset("free-fall", "M", resolution).replace(column={"gate_speed": 1.0})
    render_case(scene, tmp_path / "case")
    plan = dem_plan(scene)
    assert plan.gate_height > 1.8 * plan.W
    script = tmp_path / "in.import"
    script.write_text(IMPORT.format(L=plan.L, H=plan.H, W=plan.W, gate=tmp_path / "case" / GATE_MESH))
    run = subprocess.run(["liggghts", "-in", str(script)], cwd=tmp_path, capture_output=True, text=True)
    assert run.returncode == 0, run.stdout[-2000:]
    triangles = 2 * plan.gate_rows * plan.gate_columns
    assert f"mesh gate_mesh containing {triangles} triangle(s) successful" in run.stdout


def test_a_scene_with_a_fluid_refuses_a_lifted_gate() -> None:
    """The coupled fluid has no moving wall: the field is named with its value."""
    scene = presets.preset("inertial", "M", 6)
    with pytest.raises(SceneError, match=r"column.gate_speed = 0.25: must be left out in a scene with a fluid"):
        scene.replace(column={"gate_speed": 0.25})
