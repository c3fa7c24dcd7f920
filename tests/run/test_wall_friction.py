"""particles.wall_friction: the box's walls as a material of their own (LIGGGHTS type 3), on the real LIGGGHTS."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from cfdem_collapse.analysis.series import grains
from cfdem_collapse.case.paths import DUMP_DIR
from cfdem_collapse.cli import app
from cfdem_collapse.output.dumps import read_frames
from cfdem_collapse.scene import presets
from cfdem_collapse.study.members import apply_overrides

pytestmark = pytest.mark.solver


def _run(folder: Path, name: str, **particles: float) -> Path:
    """FM at h_i = 12 d_p, twice as tall as long (its back falls too), 100x softer (a 10x longer step), released for
    0.1 s (the column has come to rest)."""
    fields = {"column.l_i": 6.0, "particles.youngs_modulus": 2.5e6, "numerics.end_time": 0.1, "numerics.n_frames": 2,
              **{f"particles.{k}": v for k, v in particles.items()}}  # fmt: skip
    scene = apply_overrides(presets.preset("free-fall", "M", 12), fields).replace(name=name)
    scene_file = folder / f"{name}.toml"
    scene_file.write_text(scene.to_toml())
    case = folder / name
    result = CliRunner().invoke(app, ["run", "--scene", str(scene_file), "--out", str(case)])
    assert result.exit_code == 0, result.output
    return case


def _last(case: Path) -> np.ndarray:
    """(x, y) of the grains in the last frame, sorted by id."""
    frame = grains(list(read_frames(case / DUMP_DIR))[-1])
    order = np.argsort(frame["id"])
    return np.column_stack([frame["x"][order], frame["y"][order]])


def test_the_walls_own_material_with_the_grains_friction_changes_nothing_and_a_slippery_wall_lets_them_slide(
    tmp_path: Path,
) -> None:
    """A wall type of its own with the grains' friction (0.5) gives the same packing and the same deposit as the
    walls of the grains' material, to round-off; with wall_friction 0.01 the grains against the back wall (x = 0)
    slide down it: the deposit there ends lower."""
    plain, same, slippery = (
        _run(tmp_path, "plain"),
        _run(tmp_path, "same", wall_friction=0.5),
        _run(tmp_path, "slippery", wall_friction=0.01),
    )
    run_script = (slippery / "DEM/in.liggghts_run").read_text()
    assert "peratomtypepair 3 0.5 0.5 0.01 0.5 0.5 0.01 0.01 0.01 0.01" in run_script
    assert "primitive type 3 xplane 0.0" in run_script
    assert "peratomtypepair 2 " in (plain / "DEM/in.liggghts_run").read_text()
    a, b = _last(plain), _last(same)
    assert a.shape == b.shape and np.abs(a - b).max() < 1e-9, np.abs(a - b).max()
    d_p = presets.preset("free-fall", "M", 12).particles.d_p

    def height_at_the_wall(xy: np.ndarray) -> float:
        """The mean of the 5 highest grain centres within 2 d_p of the back wall."""
        return float(np.sort(xy[xy[:, 0] < 2 * d_p, 1])[-5:].mean())

    held, slid = height_at_the_wall(a), height_at_the_wall(_last(slippery))
    assert slid < held - 0.5 * d_p, (slid / d_p, held / d_p)
