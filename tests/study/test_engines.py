"""A study over the engine axis on the real solvers: the built-in coupler and cfdemSolverPiso on one scene, paired
in engines.csv (study/engines.py). Skipped, saying so, where CFDEMcoupling is not built."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from cfdem_collapse.run.cfdem_build import find_solver
from cfdem_collapse.study.engines import TOLERANCES
from tests.conftest import collapse

pytestmark = [
    pytest.mark.solver,
    pytest.mark.skipif(find_solver() is None, reason="CFDEMcoupling is not built here (`make cfdem`)"),
]

#: IM at 6 d_p, E x0.01, 0.1 s (3 inertial times t_I, 1015 CFD steps), 5 frames.
SPEC = """\
name = "engines-mini"
[base]
regime = "inertial"
size = "M"
resolution = 6
[set]
particles.youngs_modulus = 2.5e6
numerics.end_time = 0.1
numerics.n_frames = 5
[axes]
engine = ["builtin", "cfdem"]
"""


def test_engine_pairs_are_compared_on_every_quantity(tmp_path: Path) -> None:
    (tmp_path / "spec.toml").write_text(SPEC)
    study = tmp_path / "study"
    run = collapse("study", "run", str(tmp_path / "spec.toml"), "--out", str(study), "--jobs", "1")
    assert run.returncode == 0, run.stdout + run.stderr
    analyzed = collapse("study", "analyze", str(study))
    assert analyzed.returncode == 0, analyzed.stdout + analyzed.stderr
    table = pd.read_csv(study / "study.csv").set_index("id")
    assert table.loc["IM-r6-builtin", "engine"] == "builtin" and table.loc["IM-r6-cfdem", "engine"] == "cfdem"
    rows = pd.read_csv(study / "engines.csv")
    assert set(rows["builtin"]) == {"IM-r6-builtin"} and set(rows["cfdem"]) == {"IM-r6-cfdem"}
    assert set(rows["quantity"]) == set(TOLERANCES)  # the fluid's energies too: both engines wrote U fields
    assert (rows["within"] == (rows["difference"].abs() <= rows["tolerance"])).all()
    runout = rows.set_index("quantity").loc["runout"]
    assert runout["builtin_value"] > 0 and runout["cfdem_value"] > 0  # both fronts advanced
    assert abs(runout["difference"]) < 0.25  # the same collapse, within the engines' measured differences
    assert (study / "figures/engines.png").exists()
