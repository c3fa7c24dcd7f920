"""Rondon et al. (2011)'s two runs as scenes (scene/rondon.py), their study spec and the experiment's curves."""

from __future__ import annotations

from pathlib import Path

import pytest

from cfdem_collapse.errors import StudyError
from cfdem_collapse.scene import rondon, scaling
from cfdem_collapse.scene.rondon import Packing, Viscosity
from cfdem_collapse.scene.scaling import Regime
from cfdem_collapse.study.experiment import experiment_curves
from cfdem_collapse.study.members import expand
from cfdem_collapse.study.spec import find_spec, load_spec, parse_spec

LAB_ST = scaling.stokes_number(rondon.D_LAB, rondon.RHO_P, rondon.RHO_F, rondon.MU_LAB)


@pytest.mark.parametrize("resolution", [10, 15, 20, 30])
@pytest.mark.parametrize("packing", list(Packing))
def test_the_scenes_keep_the_experiments_column_st_and_density_ratio(packing: Packing, resolution: int) -> None:
    """J19's similarity: St (eq. 13) and r_rho (eq. 14) of the experiment at every resolution, the column's
    metres and phi, the dense column resolution d_p tall, the viscous regime, 40 s (dense) and 12 s (loose) of the
    experiment simulated."""
    scene = rondon.scene(packing, resolution)
    p, f = scene.particles, scene.fluid
    assert f is not None
    assert scaling.stokes_number(p.d_p, p.rho_p, f.rho_f, f.mu_f) == pytest.approx(LAB_ST, rel=1e-12)
    assert scaling.density_ratio(p.rho_p, f.rho_f) == pytest.approx(scaling.density_ratio(2500.0, 1010.0))
    assert scene.l_i == pytest.approx(0.06) and scene.h_i == pytest.approx(rondon.HEIGHT[packing])
    assert rondon.HEIGHT[Packing.DENSE] / p.d_p == pytest.approx(resolution)
    assert scene.column.solid_fraction == rondon.SOLID_FRACTION[packing]
    assert scene.regime is Regime.VISCOUS and LAB_ST == pytest.approx(0.066, abs=0.001)
    assert rondon.lab_time(scene.end_time, scene, packing) == pytest.approx(rondon.LAB_TIME_SPAN[packing])
    assert scene.domain.L >= 3.6 * scene.column.l_i  # the loose runout, 3.5 L_i, fits
    assert p.youngs_modulus == pytest.approx(0.01 * 2.5e8 * p.d_p / 1e-3)


@pytest.mark.parametrize("packing", list(Packing))
def test_the_experiments_liquid_keeps_its_viscosity_and_compares_in_seconds(packing: Packing) -> None:
    """Viscosity.EXPERIMENT: the same grains and column as the similar scene, the experiment's mu (so St grows as
    (d_p / 225 um)^1.5), LIQUID_TIME_SPAN seconds simulated and compared second for second."""
    similar, liquid = rondon.scene(packing, 15), rondon.scene(packing, 15, Viscosity.EXPERIMENT)
    assert liquid.name == f"rondon2011-{packing.value}-r15-mu_lab"
    assert liquid.fluid is not None and liquid.fluid.mu_f == rondon.MU_LAB
    assert liquid.particles == similar.particles and liquid.column == similar.column and liquid.domain == similar.domain
    p, f = liquid.particles, liquid.fluid
    growth = (p.d_p / rondon.D_LAB) ** 1.5
    assert scaling.stokes_number(p.d_p, p.rho_p, f.rho_f, f.mu_f) == pytest.approx(LAB_ST * growth, rel=1e-12)
    assert liquid.end_time == rondon.LIQUID_TIME_SPAN
    assert rondon.lab_time(1.5, liquid, packing, Viscosity.EXPERIMENT) == 1.5
    # the similar scene's t_V (~ mu h / d_p^2, mu ~ d_p^1.5) is (225 um / d_p)^0.5 of the experiment's
    assert rondon.lab_time(1.5, similar, packing) == pytest.approx(1.5 * (p.d_p / rondon.D_LAB) ** 0.5, rel=1e-12)


def test_the_shipped_spec_runs_both_columns_at_two_resolutions() -> None:
    members = expand(load_spec(find_spec("rondon2011")))
    assert [m.id for m in members] == [
        "rondon2011-dense-r15", "rondon2011-loose-r15", "rondon2011-dense-r20", "rondon2011-loose-r20",
    ]  # fmt: skip
    assert all(m.scene is not None and m.scene.column.solid_fraction is not None for m in members)
    liquid = expand(load_spec(find_spec("rondon2011_liquid")))
    assert [m.id for m in liquid] == ["rondon2011-dense-r15-mu_lab", "rondon2011-loose-r15-mu_lab"]
    assert all(
        m.scene is not None and m.scene.fluid is not None and m.scene.fluid.mu_f == rondon.MU_LAB for m in liquid
    )


@pytest.mark.parametrize(
    ("base", "message"),
    [
        ('experiment = "rondon2012"', "choose one of rondon2011"),
        ('experiment = "rondon2011"\npacking = "medium"', "choose one of dense|loose"),
        ('experiment = "rondon2011"\nregime = "viscous"', "an experiment and a preset"),
        ('regime = "viscous"\nsize = "M"\n[axes]\npacking = ["dense"]', "chooses an experiment's run"),
        ('experiment = "rondon2011"\nviscosity = "water"', "choose one of similar|experiment"),
        ('regime = "viscous"\nsize = "M"\nviscosity = "experiment"', "chooses an experiment's run"),
    ],
)
def test_a_wrong_experiment_or_packing_is_refused(base: str, message: str, tmp_path: Path) -> None:
    with pytest.raises(StudyError, match=message):
        parse_spec(f'name = "x"\n[base]\n{base}\n', tmp_path / "x.toml")


def test_the_experiments_curves_give_its_runouts_and_pressure_signs() -> None:
    """The digitised curves (studies/data/rondon2011): the loose column runs out ~2.5 L_i, the dense one ~1.0;
    positive pore pressure under the loose column, negative under the dense one."""
    runouts, extremes = {}, {}
    for packing in Packing:
        front, pressure = experiment_curves(packing)
        runouts[packing] = float(front["delta_L_over_L_i"].iloc[-1])
        extremes[packing] = (float(pressure["p_excess_Pa"].min()), float(pressure["p_excess_Pa"].max()))
    assert runouts[Packing.LOOSE] == pytest.approx(2.53, abs=0.02)
    assert runouts[Packing.DENSE] == pytest.approx(1.02, abs=0.02)
    assert extremes[Packing.DENSE][0] < -100 and extremes[Packing.LOOSE][1] > 100 and extremes[Packing.LOOSE][0] > -5
