"""The pour's contact parameters set how loose the column packs (J19: ~0.56; Rondon et al. 2011: loose and dense
immersed columns collapse differently): rolling resistance while pouring, on the real LIGGGHTS, then a release."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from cfdem_collapse.cli import app
from cfdem_collapse.output.packing_log import packed_column
from cfdem_collapse.scene import presets
from cfdem_collapse.study.members import apply_overrides


def _run(tmp_path: Path, name: str, **pour: float) -> Path:
    """FM at h_i = 8 d_p, 100x softer (a 10x longer step), poured with friction 1.0 and `pour`, released 0.02 s."""
    fields = {"particles.youngs_modulus": 2.5e6, "particles.friction_pour": 1.0, "numerics.end_time": 0.02,
              "numerics.n_frames": 2, **{f"particles.{k}": v for k, v in pour.items()}}  # fmt: skip
    scene = apply_overrides(presets.preset("free-fall", "M", 8), fields).replace(name=name)
    scene_file = tmp_path / f"{name}.toml"
    scene_file.write_text(scene.to_toml())
    case = tmp_path / name
    result = CliRunner().invoke(app, ["run", "--scene", str(scene_file), "--out", str(case)])
    assert result.exit_code == 0, result.output
    return case


def test_rolling_resistance_while_pouring_packs_the_column_looser(tmp_path: Path) -> None:
    plain, rolling = _run(tmp_path, "plain"), _run(tmp_path, "rolling", rolling_friction_pour=0.3)
    assert "rolling_friction cdt" in (rolling / "DEM" / "in.liggghts_init").read_text()
    assert "rolling_friction" not in (plain / "DEM" / "in.liggghts_init").read_text()
    assert "rolling_friction" not in (rolling / "DEM" / "in.liggghts_run").read_text()  # the release has none
    loose, dense = packed_column(rolling), packed_column(plain)
    assert loose is not None and dense is not None
    assert loose.phi < dense.phi - 0.01, (loose.phi, dense.phi)
    assert 0.45 < loose.phi  # still a packed column, not a suspension
    for case in (plain, rolling):  # the release starts from the packing's restart file and runs to its end
        assert json.loads((case / "manifest.json").read_text())["status"] == "finished"
