"""Scaling calculator against J19 section 2 and Table 1."""

from __future__ import annotations

import json
import math

import pytest
from typer.testing import CliRunner

from cfdem_collapse.cli import app
from cfdem_collapse.scene import scaling
from cfdem_collapse.scene.scaling import CASSAR, Regime

#: J19 Table 1: id -> (St, r_rho, Re).
TABLE1 = {
    "FL": (6403, 46.99, 136.25),
    "FM": (572.69, 46.99, 12.19),
    "FS": (51.22, 46.99, 1.09),
    "IL": (8.12, 1.63, 4.99),
    "IM": (8.14, 1.63, 5.00),
    "IS": (8.13, 1.63, 5.00),
    "VL": (0.06, 1.63, 0.037),
    "VM": (0.06, 1.63, 0.037),
    "VS": (0.06, 1.63, 0.037),
}
#: Table 1 prints St and Re of the viscous cases with one or two significant
#: digits (0.06, 0.037); 1% of a printed 0.06 is below its rounding, so those
#: are checked against the rounding half-width instead.
ROUNDING = {"St": {"VL": 0.005, "VM": 0.005, "VS": 0.005}, "Re": {"VL": 0.0005, "VM": 0.0005, "VS": 0.0005}}


@pytest.fixture(scope="module")
def table_json() -> list[dict]:
    result = CliRunner().invoke(app, ["scale", "--format", "json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.output)


def test_scale_json_reproduces_table1(table_json: list[dict]) -> None:
    assert [row["id"] for row in table_json] == list(TABLE1)
    for row in table_json:
        for key, expected in zip(("St", "r_rho", "Re"), TABLE1[row["id"]], strict=True):
            tolerance = max(0.01 * expected, ROUNDING.get(key, {}).get(row["id"], 0.0))
            assert row[key] == pytest.approx(expected, abs=tolerance), (row["id"], key)
        for key in ("id", "regime", "d_p", "mu_f", "rho_f", "E", "t_F", "t_I", "t_V"):
            assert key in row


def test_table1_regimes_courrech_du_pont(table_json: list[dict]) -> None:
    expected = {"F": "free-fall", "I": "inertial", "V": "viscous"}
    assert all(row["regime"] == expected[row["id"][0]] for row in table_json)


def test_rounded_viscosity_vs_similarity_rule() -> None:
    """Table 1's IS viscosity (0.09 mPa s) is rounded: St = 8.09, the rule's 0.0894 gives 8.14."""
    st_rounded = scaling.stokes_number(0.2e-3, 2650, 1000, 0.09e-3)
    mu_rule = scaling.similar_viscosity(1e-3, 1e-3, 0.2e-3)
    assert st_rounded == pytest.approx(8.09, abs=0.01)
    assert mu_rule == pytest.approx(0.0894e-3, rel=1e-3)
    assert scaling.stokes_number(0.2e-3, 2650, 1000, mu_rule) == pytest.approx(8.14, abs=0.01)


def test_similarity_rules_keep_stokes_number() -> None:
    for d in (0.2e-3, 5e-3, 3e-3):
        mu = scaling.similar_viscosity(1e-3, 1e-3, d)
        assert scaling.stokes_number(d, 2650, 1000, mu) == pytest.approx(scaling.stokes_number(1e-3, 2650, 1000, 1e-3))
    assert scaling.similar_youngs_modulus(2.5e8, 1e-3, 5e-3) == pytest.approx(1.25e9)
    k, gamma = scaling.similar_linear_contact(1.0, 1.0, 1e-3, 2e-3)
    assert (k, gamma) == pytest.approx((4.0, 2**2.5))


def test_time_scales_and_general_drag_coefficient() -> None:
    d, rho_p, rho_f, mu = 1e-3, 2650.0, 1000.0, 1e-3
    g_red = scaling.reduced_gravity(rho_p, rho_f)
    assert scaling.tau_free_fall(d, rho_p, rho_f) == pytest.approx(math.sqrt(2 * d / g_red))
    # C_d = 2/3 gives the approximate forms of eqs. 8-9 and r_rho = sqrt(rho_p / rho_f).
    assert scaling.tau_inertial(d, rho_p, rho_f) == pytest.approx(math.sqrt(2 * d * rho_p / (g_red * rho_f)))
    assert scaling.density_ratio(rho_p, rho_f) == pytest.approx(math.sqrt(rho_p / rho_f))
    # A larger C_d slows the inertial settling: tau_I ~ C_d^-1/2.
    assert scaling.tau_inertial(d, rho_p, rho_f, c_d=8 / 3) == pytest.approx(
        0.5 * scaling.tau_inertial(d, rho_p, rho_f)
    )
    # Re = St / r_rho = tau_V / tau_I (eq. 15).
    re = scaling.reynolds_number(d, rho_p, rho_f, mu)
    assert re == pytest.approx(scaling.tau_viscous(d, rho_p, mu) / scaling.tau_inertial(d, rho_p, rho_f))
    h = 30 * d
    assert scaling.t_inertial(h, d, rho_p, rho_f) == pytest.approx(
        h / scaling.terminal_velocity_inertial(d, rho_p, rho_f)
    )
    assert scaling.t_viscous(h, d, rho_p, mu) == pytest.approx(18 * mu * h / (rho_p * d * d))
    assert scaling.t_free_fall(h, rho_p, rho_f) == pytest.approx(math.sqrt(2 * h / g_red))


def test_regime_boundaries() -> None:
    assert scaling.classify(20, 5) is Regime.FREE_FALL
    assert scaling.classify(20, 3) is Regime.INERTIAL  # Re = 6.7 > 2.5
    assert scaling.classify(5, 3) is Regime.VISCOUS  # Re = 1.7 < 2.5
    assert scaling.classify(5, 1.5) is Regime.INERTIAL
    # Cassar's conceptual boundaries put J19's inertial point in the free-fall corner.
    assert scaling.classify(8.14, 1.63, CASSAR) is Regime.FREE_FALL
    assert scaling.classify(0.5, 1.63, CASSAR) is Regime.VISCOUS


def test_dem_step_limit_admits_papers_step() -> None:
    """J19 uses 1e-6 s for d_p = 1 mm, E = 2.5e8 Pa: below the limit, and close to our default."""
    limit = scaling.dem_step_limit(0.4e-3, 2650, 2.5e8, 0.24, 30e-3)
    assert 1e-6 < limit.limit < 2e-6
    assert limit.default == pytest.approx(1e-6, rel=0.05)
    # Hertz contact: the duration shortens with the impact velocity as v^-1/5.
    t1 = scaling.hertz_contact_time(0.5e-3, 2650, 2.5e8, 0.24, 1.0)
    t32 = scaling.hertz_contact_time(0.5e-3, 2650, 2.5e8, 0.24, 32.0)
    assert t1 / t32 == pytest.approx(2.0)


def test_scale_custom_scene_lists_similar_scenes() -> None:
    result = CliRunner().invoke(
        app, ["scale", "--d-p", "3e-3", "--mu-f", "5e-3", "--rho-f", "1000", "--format", "json"]
    )
    assert result.exit_code == 0, result.output
    rows = json.loads(result.output)
    assert len(rows) == 4
    st = rows[0]["St"]
    assert st == pytest.approx(scaling.stokes_number(3e-3, 2650, 1000, 5e-3))
    for row in rows[1:]:
        assert row["St"] == pytest.approx(st)
        assert row["E"] / row["d_p"] == pytest.approx(rows[0]["E"] / rows[0]["d_p"])
    assert rows[0]["models"][:3] == ["DiFeliceDrag", "gradPForce", "viscForce"]
