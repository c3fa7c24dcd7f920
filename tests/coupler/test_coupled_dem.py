"""The DEM side of every fluid preset's CFD-DEM case, executed by Debian's LIGGGHTS.

CFDEMcoupling cannot be installed here, so the coupled case is tested up to
its boundary: the real LIGGGHTS runs DEM/in.liggghts_init (the packing; its
settling stage shortened with -var n_settle, everything else as rendered) and
then DEM/in.liggghts_run from CFD/, the solver's working directory, with its
couple/cfd fixes. Standalone, Debian's LIGGGHTS accepts those fixes and
integrates with zero fluid force, so the grains fall as if dry.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest

from cfdem_collapse.analysis.series import grains
from cfdem_collapse.case.cfd import cfd_plan
from cfdem_collapse.case.paths import DUMP_DIR
from cfdem_collapse.case.render import render_case
from cfdem_collapse.output.dumps import read_frames
from cfdem_collapse.scene import presets
from tests.conftest import liggghts

pytestmark = pytest.mark.solver

FLUID_PRESETS = [(regime, size) for regime in ("inertial", "viscous") for size in ("L", "M", "S")]
SETTLE_STEPS = 3000
STANDALONE_STEPS = 400


@pytest.mark.parametrize(("regime", "size"), FLUID_PRESETS)
def test_dem_scripts_run_in_liggghts(tmp_path: Path, regime: str, size: str) -> None:
    scene = presets.preset(regime, size, 6)
    case = tmp_path / f"{regime}-{size}"
    render_case(scene, case)
    run_script = (case / "DEM/in.liggghts_run").read_text()
    context = cfd_plan(scene)
    # The pairing the solver relies on (facts 5.1): map array, the coupling fix, then the force fix.
    assert "atom_modify     map array" in run_script
    assert re.search(rf"couple/cfd couple_every {context.coupling_interval} mpi", run_script)
    assert context.implicit_force == ("couple/cfd/force/implicit" in run_script)
    assert run_script.rstrip().endswith("run             0")
    assert f"processors      {context.processors}" in run_script

    out = liggghts(case / "DEM", "-in", "in.liggghts_init", "-var", "n_settle", str(SETTLE_STEPS))
    n_column = int(re.search(r"TRIMMED n_column=(\d+)", out).group(1))
    assert (case / "DEM/post/packing.restart").stat().st_size > 0

    driver = case / "CFD" / "in.standalone"
    driver.write_text(f"include ../DEM/in.liggghts_run\nrun {STANDALONE_STEPS}\n")
    out = liggghts(case / "CFD", "-in", "in.standalone")
    assert "ERROR" not in out
    frames = [grains(f) for f in read_frames(case / DUMP_DIR)]
    assert len(frames[0]) == len(frames[-1]) == n_column
    # Zero fluid force standalone: the released grains only gain energy from gravity.
    dt = scene.dt * STANDALONE_STEPS
    assert np.abs(frames[-1]["vy"]).max() <= 9.81 * dt * 1.01


def test_coupled_resume_starts_from_the_cfdem_checkpoint(tmp_path: Path) -> None:
    """With CFDEM_COLLAPSE_RESUME=1 the coupled script reads the checkpoint writeLiggghts leaves."""
    scene = presets.preset("inertial", "M", 6)
    case = tmp_path / "IM"
    render_case(scene, case)
    liggghts(case / "DEM", "-in", "in.liggghts_init", "-var", "n_settle", str(SETTLE_STEPS))
    # What cfdemSolverPiso's writeLiggghts does at a write time: write_restart <path>/<writeName>.
    driver = case / "CFD" / "in.first"
    driver.write_text(
        f"include ../DEM/in.liggghts_run\nrun {STANDALONE_STEPS}\n"
        "write_restart ../DEM/post/restart/liggghts.restartCFDEM\n"
    )
    liggghts(case / "CFD", "-in", "in.first")
    again = case / "CFD" / "in.again"
    again.write_text("include ../DEM/in.liggghts_run\nrun 10\n")
    env = {**os.environ, "CFDEM_COLLAPSE_RESUME": "1"}
    out = liggghts(case / "CFD", "-in", "in.again", env=env)
    first_row = re.search(r"^\s+Step.*\n\s+(\d+)\s", out, re.M)
    assert int(first_row.group(1)) == STANDALONE_STEPS
