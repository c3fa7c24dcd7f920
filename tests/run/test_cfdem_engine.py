"""`collapse run --engine cfdem`: the command sequence up to cfdemSolverPiso's launch, and the errors.

These run whether or not CFDEMcoupling is built (`make cfdem`): the sequences and refusals with the build or
without it; the three that need the not-built path hide the build (`no_cfdem`: an empty $CFDEM_PREFIX, PATH
without cfdemSolverPiso). The real solver's
runs are in test_cfdem_runs.py. What is checked: the printed sequence is complete and consistent with
the rendered case (decomposition, processor grids, mpirun), and the errors are clear.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cfdem_collapse.case.render import render_case
from cfdem_collapse.cli import app
from cfdem_collapse.run.cfdem_build import PREFIX_ENV, SOLVER
from cfdem_collapse.run.solver_env import run_foam
from cfdem_collapse.scene import presets

pytestmark = pytest.mark.solver


@pytest.fixture
def no_cfdem(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    """The environment of a machine without CFDEMcoupling: an empty build prefix, no solver on PATH."""
    empty = tmp_path / "no-cfdem"
    empty.mkdir()
    monkeypatch.setenv(PREFIX_ENV, str(empty))
    path = [d for d in os.environ["PATH"].split(os.pathsep) if not (Path(d) / SOLVER).exists()]
    monkeypatch.setenv("PATH", os.pathsep.join(path))
    return dict(os.environ)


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
    assert steps[3].endswith("cfdemSolverPiso")  # by name, or the build's path (and its environment) where built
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
        "cfdemSolverPiso -parallel",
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


def test_missing_solver_names_the_build_and_alternative(tmp_path: Path, no_cfdem: dict[str, str]) -> None:
    result = subprocess.run(
        [str(Path(sys.executable).with_name("collapse")), "run", str(rendered(tmp_path, 1)), "--engine", "cfdem"],
        capture_output=True,
        text=True,
        env=no_cfdem,
    )
    assert result.returncode == 2
    assert "cfdemSolverPiso not found" in result.stderr
    assert "make cfdem" in result.stderr and "--engine builtin" in result.stderr


def test_auto_runs_the_builtin_coupler_without_a_build(tmp_path: Path, no_cfdem: dict[str, str]) -> None:
    assert dry_run(rendered(tmp_path, 1), "--engine", "auto")[0] == "engine: builtin"


def test_an_unfinished_build_is_refused_with_how_to_finish_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, no_cfdem: dict[str, str]
) -> None:
    prefix = tmp_path / "half-built"
    (prefix / "bin").mkdir(parents=True)
    (prefix / "bin" / SOLVER).write_text("")  # the build stopped before writing its stamp
    monkeypatch.setenv(PREFIX_ENV, str(prefix))
    result = CliRunner().invoke(app, ["run", str(rendered(tmp_path, 1)), "--engine", "cfdem"])
    assert result.exit_code == 2
    assert "unfinished CFDEMcoupling build" in result.output and "make cfdem" in result.output


def test_processor_count_is_the_scenes(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["run", str(rendered(tmp_path, 2)), "--engine", "cfdem", "--dry-run", "--np", "3"])
    assert result.exit_code == 2
    assert "--np 3" in result.output and "numerics.n_procs = 2" in result.output


def test_resume_needs_a_checkpoint(tmp_path: Path) -> None:
    """A case that has not run has nothing to resume: not even the packing's checkpoint."""
    result = CliRunner().invoke(app, ["run", str(rendered(tmp_path, 1)), "--engine", "cfdem", "--dry-run", "--resume"])
    assert result.exit_code == 2
    assert "nothing to resume" in result.output and "packing.checkpoint" in result.output


def test_dry_scene_refuses_cfdem(tmp_path: Path) -> None:
    case = tmp_path / "FM"
    render_case(presets.preset("free-fall", "M", 10), case)
    result = CliRunner().invoke(app, ["run", str(case), "--engine", "cfdem", "--dry-run"])
    assert result.exit_code == 2 and "DEM only" in result.output
