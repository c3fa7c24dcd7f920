"""`collapse run --engine cfdem`: the command sequence up to cfdemSolverPiso's launch.

CFDEMcoupling is not installable here; no test fakes cfdemSolverPiso. What is
checked: the printed sequence is complete and consistent with the rendered
case (decomposition, processor grids, mpirun), and the errors are clear.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cfdem_collapse.case.render import render_case
from cfdem_collapse.cli import app
from cfdem_collapse.run.solver_env import run_foam
from cfdem_collapse.scene import presets

pytestmark = pytest.mark.skipif(shutil.which("cfdemSolverPiso") is not None, reason="tests the not-installed path")


def rendered(tmp_path: Path, n_procs: int) -> Path:
    case = tmp_path / f"IM-np{n_procs}"
    render_case(presets.preset("inertial", "M", 10).replace(numerics={"n_procs": n_procs}), case)
    return case


def dry_run(case: Path, *extra: str) -> list[str]:
    result = CliRunner().invoke(app, ["run", str(case), "--engine", "cfdem", "--dry-run", *extra])
    assert result.exit_code == 0, result.output
    return result.output.splitlines()


def test_serial_sequence(tmp_path: Path) -> None:
    lines = dry_run(rendered(tmp_path, 1))
    assert lines[0] == "engine: cfdem"
    steps = [re.search(r"&& (.*)\)$", line).group(1) for line in lines[1:]]
    assert steps[0] == "blockMesh" and steps[1] == "checkMesh"
    assert steps[2].endswith("liggghts -in in.liggghts_init")
    assert steps[3] == "cfdemSolverPiso"
    assert len(steps) == 4 and not any("mpirun" in s or "decomposePar" in s for s in steps)


def test_parallel_sequence_matches_decomposition(tmp_path: Path) -> None:
    case = rendered(tmp_path, 2)
    lines = dry_run(case)
    text = "\n".join(lines)
    order = [
        "blockMesh",
        "checkMesh",
        "-np 2 stdbuf -oL",
        "decomposePar",
        "-np 2 cfdemSolverPiso -parallel",
        "reconstructPar -noLagrangian",
    ]
    positions = [text.index(fragment) for fragment in order]
    assert positions == sorted(positions)
    subdomains = run_foam(
        ["foamDictionary", "-entry", "numberOfSubdomains", "-value", "system/decomposeParDict"], case / "CFD"
    )
    assert subdomains.stdout.strip() == "2"
    for script in ("in.liggghts_init", "in.liggghts_run"):
        grid = re.search(r"^processors\s+(\d+) (\d+) (\d+)", (case / "DEM" / script).read_text(), re.M)
        assert int(grid[1]) * int(grid[2]) * int(grid[3]) == 2, script
    # Done steps are skipped: after blockMesh, the printed sequence starts at the packing.
    assert run_foam(["blockMesh"], case / "CFD").returncode == 0
    assert "blockMesh" not in "\n".join(dry_run(case))


def test_missing_solver_names_install_and_alternative(tmp_path: Path) -> None:
    result = subprocess.run(
        [str(Path(sys.executable).with_name("collapse")), "run", str(rendered(tmp_path, 1)), "--engine", "cfdem"],
        capture_output=True,
        text=True,
    )
    assert result.returncode != 0
    assert "cfdemSolverPiso not found on PATH" in result.stderr and "--engine builtin" in result.stderr


def test_processor_count_is_the_scenes(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["run", str(rendered(tmp_path, 2)), "--engine", "cfdem", "--dry-run", "--np", "3"])
    assert result.exit_code == 2
    assert "--np 3" in result.output and "numerics.n_procs = 2" in result.output


def test_resume_needs_a_checkpoint(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["run", str(rendered(tmp_path, 1)), "--engine", "cfdem", "--dry-run", "--resume"])
    assert result.exit_code == 2
    assert "nothing to resume" in result.output and "liggghts.restartCFDEM" in result.output


def test_dry_scene_refuses_cfdem(tmp_path: Path) -> None:
    case = tmp_path / "FM"
    render_case(presets.preset("free-fall", "M", 10), case)
    result = CliRunner().invoke(app, ["run", str(case), "--engine", "cfdem", "--dry-run"])
    assert result.exit_code == 2 and "DEM only" in result.output
