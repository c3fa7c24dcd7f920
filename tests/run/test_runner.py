"""`collapse run` behaviour on the real LIGGGHTS: errors, interruption, resume, --force, --dry-run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rich.console import Console
from typer.testing import CliRunner

from cfdem_collapse.case.paths import DUMP_DIR, RESTART_DIR
from cfdem_collapse.case.render import dem_plan, render_case
from cfdem_collapse.cli import app
from cfdem_collapse.errors import RunError
from cfdem_collapse.output.dumps import read_frames
from cfdem_collapse.run import runner
from cfdem_collapse.run.engines import RunOptions
from cfdem_collapse.run.manifest import Manifest
from cfdem_collapse.run.processes import Command
from cfdem_collapse.scene import presets
from cfdem_collapse.scene.definition import Scene
from tests.conftest import COLLAPSE, collapse, interruptible

pytestmark = pytest.mark.solver


def tiny_scene():
    """A small, soft, short dry scene: behaviour tests, not physics (E is 100x below FM's)."""
    return presets.preset("free-fall", "M", 6).replace(
        name="tiny", particles={"youngs_modulus": 2.5e6}, numerics={"end_time": 0.06, "n_frames": 12}
    )


@pytest.fixture(scope="module")
def packed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny case with its packing done (shared by the tests that copy it)."""
    case = tmp_path_factory.mktemp("runner") / "tiny"
    render_case(tiny_scene(), case)
    result = collapse("run", str(case))
    assert result.returncode == 0, result.stderr
    return case


def copy_case(src: Path, dst: Path, scene: Scene | None = None) -> Path:
    """A fresh, not yet released case of `scene` (default: the tiny scene) with src's packing: the same pour,
    as long as the scene differs from src's in its release only."""
    render_case(scene or tiny_scene(), dst)
    (dst / "DEM/post").mkdir(parents=True)
    (dst / "DEM/post/packing.restart").write_bytes((src / "DEM/post/packing.restart").read_bytes())
    return dst


def test_missing_solver_is_named(tmp_path: Path) -> None:
    case = tmp_path / "c"
    render_case(tiny_scene(), case)
    env = dict(os.environ, PATH=str(Path(sys.executable).parent))
    result = collapse("run", str(case), env=env)
    assert result.returncode != 0
    assert "liggghts not found on PATH" in result.stderr and "apt-get install liggghts" in result.stderr


def test_solver_failing_mid_run_reports_its_log_and_stays_resumable(packed: Path, tmp_path: Path) -> None:
    """The release script runs a few restart intervals, then hits a command LIGGGHTS does not know."""
    case = copy_case(packed, tmp_path / "broken")
    script = case / "DEM/in.liggghts_run"
    original = script.read_text()
    first_steps = 3 * dem_plan(tiny_scene()).restart_interval + 1
    script.write_text(original.replace("\nrun ", f"\nrun {first_steps}\nnot_a_command\nrun ", 1))
    result = collapse("run", str(case))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()  # progress lines, then the error and the log's last lines
    at = next(i for i, line in enumerate(lines) if line.startswith("error: "))
    first, tail = lines[at], lines[at + 1 :]
    assert first.startswith("error: release failed (exit 1)") and "logs/release.log" in first and "--resume" in first
    assert any("Unknown command: not_a_command" in line for line in tail)  # the log's last lines follow
    assert "Traceback" not in result.stderr
    manifest = json.loads((case / "manifest.json").read_text())
    assert manifest["status"] == "failed" and manifest["commands"][-1]["exit_status"] != 0
    assert "not_a_command" in script.read_text()  # what the user wrote is kept
    assert len(list((case / RESTART_DIR).glob("run.*.restart"))) >= 3

    script.write_text(original)
    resumed = collapse("run", str(case), "--resume")
    assert resumed.returncode == 0, resumed.stderr
    scene = tiny_scene()
    steps = [frame.step for frame in read_frames(case / DUMP_DIR)]
    assert steps[-1] == scene.n_steps - scene.n_steps % scene.output_every
    assert steps == sorted(set(steps))
    assert json.loads((case / "manifest.json").read_text())["status"] == "finished"


def test_interrupt_then_resume(packed: Path, tmp_path: Path) -> None:
    case = copy_case(packed, tmp_path / "interrupted")
    process = interruptible([str(COLLAPSE), "run", str(case)], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 300
    while not list((case / RESTART_DIR).glob("run.*.restart")) and time.time() < deadline:
        time.sleep(0.2)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode != 0
    assert "interrupted" in stderr and "--resume" in stderr
    manifest = json.loads((case / "manifest.json").read_text())
    assert manifest["status"] == "interrupted"
    stopped = manifest["commands"][-1]
    assert stopped["exit_status"] == "interrupted"
    assert 0 < stopped["cpu_time"] <= stopped["wall_time"] + 0.5  # what the stopped LIGGGHTS had used counts
    frames_before = len(list((case / DUMP_DIR).glob("dump*")))

    again = collapse("run", str(case))
    assert again.returncode != 0 and "--resume" in again.stderr

    resumed = collapse("run", str(case), "--resume")
    assert resumed.returncode == 0, resumed.stderr
    progress = [line for line in resumed.stderr.splitlines() if line.startswith("release: t = ")]
    assert progress and "ETA" not in progress[0], progress  # its first reading is no rate yet
    assert "100%" in progress[-1] and "ETA" not in progress[-1], progress
    steps = [frame.step for frame in read_frames(case / DUMP_DIR)]
    scene = tiny_scene()
    assert steps[-1] == scene.n_steps - scene.n_steps % scene.output_every
    assert steps == sorted(set(steps)) and len(steps) >= frames_before
    assert json.loads((case / "manifest.json").read_text())["status"] == "finished"


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM])
def test_a_run_started_in_the_background_stops_with_its_solver(packed: Path, tmp_path: Path, stop) -> None:
    """`collapse run ... &` from a script starts with SIGINT ignored; kill -INT and kill -TERM still stop it as
    Ctrl-C does: the run records itself interrupted and no LIGGGHTS it started is left running in the case."""
    case = copy_case(packed, tmp_path / stop.name)
    process = subprocess.Popen(
        [str(COLLAPSE), "run", str(case)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),  # what `&` in a script gives
    )
    deadline = time.time() + 300
    while not list((case / RESTART_DIR).glob("run.*.restart")) and time.time() < deadline:
        time.sleep(0.2)
    process.send_signal(stop)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode != 0 and "interrupted" in stderr, stderr
    assert json.loads((case / "manifest.json").read_text())["status"] == "interrupted"
    left = [p for p in Path("/proc").iterdir() if p.name.isdigit() and _cwd(p).is_relative_to(case)]
    assert not left, [(p / "cmdline").read_bytes() for p in left]


def _cwd(process: Path) -> Path:
    try:
        return (process / "cwd").readlink()
    except OSError:  # gone, or not ours to read
        return Path("/")


def test_an_interrupt_between_two_commands_leaves_the_run_interrupted(tmp_path: Path) -> None:
    """Ctrl-C after a command has ended and before the next is recorded (here while the runner asks what runs
    next, as after a packing attempt): the manifest says interrupted and the finished command is kept, so the run
    resumes; it does not stay `running`, which a study would take for a run still going."""
    case = tmp_path / "between"
    render_case(tiny_scene(), case)

    def interrupt(_print: object) -> Command | None:
        raise KeyboardInterrupt

    first = Command("packing", ["true"], case / "DEM", then=interrupt)
    with pytest.raises(RunError, match="interrupted between commands.*--resume"):
        runner._run_commands(case, tiny_scene(), [first], Manifest.open(case), options=RunOptions(), console=Console())
    manifest = json.loads((case / "manifest.json").read_text())
    assert manifest["status"] == "interrupted"
    assert [(c["name"], c["exit_status"]) for c in manifest["commands"]] == [("packing", 0)]


def test_force_archives_previous_results(packed: Path) -> None:
    before = sorted(p.name for p in (packed / DUMP_DIR).glob("dump*"))
    result = collapse("run", str(packed), "--force")
    assert result.returncode == 0, result.stderr
    archives = list((packed / "archive").iterdir())
    assert len(archives) == 1
    assert sorted(p.name for p in (archives[0] / DUMP_DIR).glob("dump*")) == before
    old = json.loads((archives[0] / "manifest.json").read_text())
    assert old["status"] == "finished"
    # the packing is kept and reused: the new manifest keeps its record (grains, phi) and its command's cost
    new = json.loads((packed / "manifest.json").read_text())
    assert new["status"] == "finished" and new["packing"] == old["packing"] and new["packing"]["grains"] > 0
    packing = [c for c in old["commands"] if c["name"] == "packing"]
    assert packing and [c for c in new["commands"] if c["name"] == "packing"] == packing
    assert new["cpu_time"] >= sum(c["cpu_time"] for c in packing) + new["commands"][-1]["cpu_time"]
    assert all(Path(c["log"]).is_file() for c in new["commands"])  # the packing's log, from which study.csv reads phi


def test_dry_run_prints_commands(tmp_path: Path) -> None:
    case = tmp_path / "d"
    result = CliRunner().invoke(
        app, ["run", "--scene", str(_scene_file(tmp_path)), "--out", str(case), "--dry-run", "--np", "2"]
    )
    assert result.exit_code == 0, result.output
    assert "engine: liggghts" in result.output
    assert "mpirun -np 2" in result.output and "-in in.liggghts_init" in result.output
    assert "-in in.liggghts_run" in result.output
    assert not (case / "manifest.json").exists()


def _scene_file(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(tiny_scene().to_toml())
    return path
