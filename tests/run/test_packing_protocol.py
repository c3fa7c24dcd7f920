"""The pour's contact parameters set how loose the column packs (J19: ~0.56; Rondon et al. 2011: loose and dense
immersed columns collapse differently): rolling resistance while pouring, on the real LIGGGHTS, then a release;
and a packing killed while it settles goes on from its checkpoint."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cfdem_collapse.cli import app
from cfdem_collapse.output.packing_log import packed_column
from cfdem_collapse.scene import presets
from cfdem_collapse.study.members import apply_overrides
from tests.conftest import COLLAPSE, collapse
from tests.run.test_faults import kill

pytestmark = pytest.mark.solver


def _scene_file(folder: Path, name: str, **pour: float) -> Path:
    """FM at h_i = 8 d_p, 100x softer (a 10x longer step), poured with friction 1.0 and `pour`, released 0.02 s."""
    fields = {"particles.youngs_modulus": 2.5e6, "particles.friction_pour": 1.0, "numerics.end_time": 0.02,
              "numerics.n_frames": 2, **{f"particles.{k}": v for k, v in pour.items()}}  # fmt: skip
    scene = apply_overrides(presets.preset("free-fall", "M", 8), fields).replace(name=name)
    scene_file = folder / f"{name}.toml"
    scene_file.write_text(scene.to_toml())
    return scene_file


def _run(folder: Path, name: str, **pour: float) -> Path:
    """_scene_file's scene run through the CLI to its end."""
    case = folder / name
    result = CliRunner().invoke(app, ["run", "--scene", str(_scene_file(folder, name, **pour)), "--out", str(case)])
    assert result.exit_code == 0, result.output
    return case


@pytest.fixture(scope="module")
def plain(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The plain protocol's case, run once without interruption."""
    return _run(tmp_path_factory.mktemp("packing"), "plain")


def test_rolling_resistance_while_pouring_packs_the_column_looser(plain: Path, tmp_path: Path) -> None:
    rolling = _run(tmp_path, "rolling", rolling_friction_pour=0.3)
    assert "rolling_friction cdt" in (rolling / "DEM" / "in.liggghts_init").read_text()
    assert "rolling_friction" not in (plain / "DEM" / "in.liggghts_init").read_text()
    assert "rolling_friction" not in (rolling / "DEM" / "in.liggghts_run").read_text()  # the release has none
    loose, dense = packed_column(rolling), packed_column(plain)
    assert loose is not None and dense is not None
    assert loose.phi < dense.phi - 0.01, (loose.phi, dense.phi)
    assert 0.45 < loose.phi  # still a packed column, not a suspension
    for case in (plain, rolling):  # the release starts from the packing's restart file and runs to its end
        assert json.loads((case / "manifest.json").read_text())["status"] == "finished"


def test_a_packing_killed_while_it_settles_goes_on_from_its_checkpoint(plain: Path, tmp_path: Path) -> None:
    """SIGKILL half a second after the settling column's first checkpoint: `--resume` continues the packing from
    it (its log starts past step 0, nothing written over), writes the packing, drops the checkpoint, and the
    column packs as the uninterrupted run's does."""
    case = tmp_path / "killed"
    argv = [str(COLLAPSE), "run", "--scene", str(_scene_file(tmp_path, "plain")), "--out", str(case)]
    process = subprocess.Popen(argv, start_new_session=True, stderr=subprocess.DEVNULL)
    checkpoint = case / "DEM/post/packing.checkpoint"
    deadline = time.time() + 120
    while not checkpoint.exists() and process.poll() is None and time.time() < deadline:
        time.sleep(0.02)
    time.sleep(0.5)
    kill(process)
    assert checkpoint.exists() and not (case / "DEM/post/packing.restart").exists()
    first_log = (case / "logs/packing.log").read_bytes()
    result = collapse("run", str(case), "--resume")
    assert result.returncode == 0, result.stderr
    assert (case / "logs/packing.log").read_bytes() == first_log
    resumed = (case / "logs/packing.1.log").read_text().splitlines()
    header = next(i for i, line in enumerate(resumed) if line.split()[:2] == ["Step", "simtime"])
    assert int(resumed[header + 1].split()[0]) > 0, "the resumed packing started over"
    assert not checkpoint.exists()
    killed, uninterrupted = packed_column(case), packed_column(plain)
    assert killed is not None and uninterrupted is not None
    assert abs(killed.phi - uninterrupted.phi) < 0.005, (killed.phi, uninterrupted.phi)
    assert json.loads((case / "manifest.json").read_text())["status"] == "finished"
