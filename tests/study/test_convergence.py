"""The extrapolation to h_i / d_p -> inf (study/convergence.py): it recovers a known limit and order, its
uncertainty covers the limit under noise, it refuses a sequence no order p > 0 fits, and on the committed dry
accuracy-cost study it says what that study shows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cfdem_collapse.study.convergence import analyze, extrapolate, groups, resolution_within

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


def test_the_committed_dry_study_is_not_converged_at_j19s_setting(tmp_path: Path) -> None:
    """accuracy_cost_free-fall, FM at h_i = 10-30 d_p: at J19's E and at E x0.1 no limit is in reach; one group
    per Young's modulus, and analyze writes the table and the figure."""
    members = pd.read_csv(COMMITTED)
    found = groups(members)
    assert sorted(key["particles.youngs_modulus"] for key, _ in found) == [2.5e6, 2.5e7, 2.5e8]
    written = analyze(tmp_path, members)
    assert [path.name for path in written] == ["convergence.csv", "convergence.png"]
    table = pd.read_csv(tmp_path / "convergence.csv")
    runout = table[table["quantity"] == "runout"].set_index("particles.youngs_modulus")
    assert runout.loc[2.5e8, "limit"] != runout.loc[2.5e8, "limit"]  # NaN: no limit
    assert runout.loc[2.5e7, "limit"] != runout.loc[2.5e7, "limit"]
    assert (tmp_path / "figures/convergence.png").stat().st_size > 10_000
