"""A study of Rondon et al. (2011)'s loose column, run on the real solvers at 6 d_p and compared with the
experiment (study/experiment.py): experiment.csv and its figure."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
import pytest

from cfdem_collapse.scene import rondon
from tests.conftest import collapse

pytestmark = pytest.mark.solver

#: 0.12 s of the 6 d_p scene is 0.67 s of the experiment's (units of t_V): past its first loose profile (0.66 s).
SPEC = """name = "rondon-mini"
description = "the loose column at 6 d_p for 0.67 s of the experiment"
engine = "builtin"

[base]
experiment = "rondon2011"
resolution = 6
packing = "loose"

[set]
numerics.end_time = 0.12
numerics.n_frames = 4

[[members]]
numerics.seed = 3
"""


def test_a_loose_column_at_6_dp_is_compared_with_the_experiment(tmp_path: Path) -> None:
    spec, study = tmp_path / "rondon-mini.toml", tmp_path / "study"
    spec.write_text(SPEC)
    for command in (("study", "run", str(spec), "--out", str(study)), ("study", "analyze", str(study))):
        result = collapse(*command)
        assert result.returncode == 0, result.stderr
    row = pd.read_csv(study / "experiment.csv").iloc[0]
    scene = rondon.scene("loose", 6)
    assert (row["packing"], row["resolution"], row["viscosity"]) == ("loose", 6, "similar")
    assert abs(row["phi"] - rondon.SOLID_FRACTION[rondon.Packing.LOOSE]) <= 0.005  # packed to its phi
    # the run ends on its last whole frame at or past 0.12 s (case/cfd.py), in the experiment's seconds
    assert rondon.lab_time(0.12, scene, "loose") <= row["simulated_s"] < 1.32  # the next profile's time
    assert math.isnan(row["runout_2s"]) and row["runout_2s_experiment"] > 2  # past the member's span: not compared
    assert row["profile_t_s"] == 0.66  # the experiment's last profile within the span
    assert 0 < row["h_deposit_m"] <= rondon.HEIGHT[rondon.Packing.LOOSE] + 2 * scene.d_p
    assert 0 < row["h_deposit_experiment_m"] < rondon.HEIGHT[rondon.Packing.LOOSE]
    series = pd.read_csv(study / "members" / row["id"] / "post" / "series.csv")
    assert series["p_e"].max() > 10  # Pa: the loose column contracts and the liquid carries part of its weight
    assert (study / "figures" / "experiment.png").stat().st_size > 10_000
