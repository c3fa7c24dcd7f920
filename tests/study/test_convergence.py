"""The extrapolation to h_i / d_p -> inf (study/convergence.py): it recovers a known limit and order, its
uncertainty covers the limit under noise, it refuses a sequence no order p > 0 fits, on the committed dry
accuracy-cost study it says what that study shows, and a study that continues it takes its members."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cfdem_collapse.study.convergence import analyze, extrapolate, groups, resolution_within
from cfdem_collapse.study.folder import SPEC

RESOLUTIONS = [10.0, 14.0, 20.0, 30.0, 40.0, 50.0]
COMMITTED = Path(__file__).resolve().parents[2] / "studies/results/accuracy_cost_free-fall/study.csv"


def power_law(limit: float, c: float, p: float) -> list[float]:
    return [limit + c * r**-p for r in RESOLUTIONS]


def test_a_power_law_gives_its_limit_and_order() -> None:
    fit = extrapolate("runout", RESOLUTIONS, power_law(2.0, -6.0, 1.3))
    assert fit.converging and fit.limit == pytest.approx(2.0, abs=1e-6) and fit.order == pytest.approx(1.3, abs=1e-4)
    assert fit.check == pytest.approx(0.0, abs=1e-6)  # the fit without the finest member predicts it
    assert resolution_within(fit, 0.05) == 30.0  # 2 - 6 * 30^-1.3 = 1.928: 3.6% below the limit; 20 d_p: 6.1%


def test_under_noise_the_uncertainty_covers_the_limit() -> None:
    """Noise of 0.004 (a third of the last increment): most draws stay in the asymptotic range, and where
    they do, the limit lies within twice the stated uncertainty."""
    rng = np.random.default_rng(7)
    fits = [
        extrapolate("runout", RESOLUTIONS, (np.array(power_law(2.0, -6.0, 1.3)) + rng.normal(0.0, 0.004, 6)).tolist())
        for _ in range(20)
    ]
    converging = [fit for fit in fits if fit.converging]
    assert len(converging) >= 14
    covered = [abs(fit.limit - 2.0) <= 2.0 * fit.uncertainty for fit in converging]  # type: ignore[operator]
    assert sum(covered) >= 0.9 * len(converging)


def test_a_sequence_that_grows_faster_with_resolution_has_no_limit() -> None:
    fit = extrapolate("runout", RESOLUTIONS[:4], [1.376, 1.460, 1.617, 1.856])  # differences 0.08, 0.16, 0.24
    assert not fit.converging and "asymptotic range" in fit.reason
    assert resolution_within(fit, 0.05) is None
    assert not extrapolate("runout", RESOLUTIONS[:2], [1.0, 1.1]).converging


def test_an_oscillating_sequence_converges_to_the_band_of_its_finest_three() -> None:
    fit = extrapolate("runout_h20", RESOLUTIONS[1:], [0.929, 0.975, 1.0, 1.025, 1.01])  # the steps change sign
    assert fit.converging and fit.order is None and "oscillating" in fit.reason
    assert fit.limit == pytest.approx((1.0 + 1.025 + 1.01) / 3) and fit.uncertainty == pytest.approx(1.025 - fit.limit)
    assert resolution_within(fit, 0.05) == 20.0  # 0.975 is 3.6% below the limit, 0.929 8.2%


def test_a_sequence_whose_finest_two_are_equal_has_settled() -> None:
    """A binned deposit front that stops moving (1.017, 1.0, 1.0): the band of the finest three, not 'no limit'."""
    fit = extrapolate("runout_h20", RESOLUTIONS[1:], [0.893, 0.95, 1.017, 1.0, 1.0])
    assert fit.converging and fit.order is None and fit.reason.startswith("settled")
    assert fit.limit == pytest.approx((1.017 + 2.0) / 3) and fit.uncertainty == pytest.approx(1.017 - fit.limit)


def test_the_committed_dry_study_is_not_converged_at_j19s_setting(tmp_path: Path) -> None:
    """accuracy_cost_free-fall, FM at h_i = 10-30 d_p: at J19's E and at E x0.1 no limit is in reach; one group
    per Young's modulus, and analyze writes the table and the figure."""
    members = pd.read_csv(COMMITTED)
    shutil.copy(COMMITTED.with_name(SPEC), tmp_path / SPEC)
    found = groups(members)
    assert sorted(key["particles.youngs_modulus"] for key, _ in found) == [2.5e6, 2.5e7, 2.5e8]
    written = analyze(tmp_path, members)
    assert [path.name for path in written] == ["convergence.csv", "convergence.png"]
    table = pd.read_csv(tmp_path / "convergence.csv")
    runout = table[table["quantity"] == "runout"].set_index("particles.youngs_modulus")
    assert runout.loc[2.5e8, "limit"] != runout.loc[2.5e8, "limit"]  # NaN: no limit
    assert runout.loc[2.5e7, "limit"] != runout.loc[2.5e7, "limit"]
    soft = runout.loc[2.5e6]  # the one group with a limit: each member's distance to it
    values = np.array(soft["values"].split(), dtype=float)
    expected = np.abs(values - soft["limit"]) / soft["limit"]
    assert np.allclose(np.array(soft["errors"].split(), dtype=float), expected, atol=6e-4)
    assert (tmp_path / "figures/convergence.png").stat().st_size > 10_000


#: A study that continues accuracy_cost_free-fall's members at J19's E to 40 and 50 d_p on two ranks.
CONTINUING = """name = "continuing"
description = "accuracy_cost_free-fall at J19's E, continued to finer resolutions"
continues = "accuracy_cost_free-fall"

[base]
regime = "free-fall"
size = "M"

[set]
particles.youngs_modulus = 2.5e8
numerics.n_procs = 2

[axes]
resolution = [40, 50]
"""


def test_a_continuing_study_takes_the_members_that_are_its_own_scenes(tmp_path: Path) -> None:
    """A study that continues accuracy_cost_free-fall: of that study's 12 members only the four at J19's E are
    the continuing study's scene at their resolution (run on one rank, not two); they form its group even
    before any of its own members has finished."""
    (tmp_path / SPEC).write_text(CONTINUING)
    own = pd.DataFrame({"id": ["FM-r40", "FM-r50"], "resolution": [40, 50], "state": ["running", "pending"]})
    for quantity in ("runout", "t_95", "t_arrest"):
        own[quantity] = np.nan
    analyze(tmp_path, own)
    table = pd.read_csv(tmp_path / "convergence.csv")
    assert list(table["quantity"]) == ["runout", "t_95", "t_arrest"]
    assert set(table["sources"]) == {"accuracy_cost_free-fall"}
    runout = table.set_index("quantity").loc["runout"]
    assert runout["resolutions"] == "10 14 20 30"
    committed = pd.read_csv(COMMITTED).set_index("id")
    assert runout["values"].split()[-1] == f"{committed.loc['FM-r30-E2.5e8', 'runout']:.4g}"
