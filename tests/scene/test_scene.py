"""Scenes: presets, TOML round trip, validation messages, physics selection."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from cfdem_collapse.cli import app
from cfdem_collapse.scene import presets
from cfdem_collapse.scene.definition import Scene, SceneError
from cfdem_collapse.scene.physics import select_physics
from cfdem_collapse.scene.scaling import Regime


@pytest.fixture
def im() -> Scene:
    return presets.preset("inertial", "M", 10)


def test_preset_geometry_and_similarity() -> None:
    paper = presets.preset("inertial", "M", presets.PAPER_RESOLUTION)
    assert (paper.domain.L, paper.domain.H, paper.domain.W) == (150, 80, 10)
    assert paper.l_i == pytest.approx(0.03) and paper.column.aspect_ratio == 1
    coarse = presets.preset("viscous", "S", 10)
    assert coarse.column.h_i == 10 and coarse.domain.L == 50
    assert coarse.fluid is not None and coarse.fluid.mu_f == pytest.approx(0.134 * 0.2**1.5)
    assert presets.preset("free-fall", "L").fluid is None


def test_diameter_classes_are_gaussian(im: Scene) -> None:
    classes = im.diameter_classes
    mean = sum(d * f for d, f in classes)
    std = sum(f * (d - mean) ** 2 for d, f in classes) ** 0.5
    assert sum(f for _, f in classes) == pytest.approx(1.0)
    assert mean == pytest.approx(im.d_p)
    assert std == pytest.approx(0.1 * im.d_p, rel=0.15)  # 5-point sampling truncates the tails


def test_toml_round_trip(tmp_path: Path, im: Scene) -> None:
    path = tmp_path / "scene.toml"
    path.write_text(im.to_toml())
    assert Scene.load(path) == im
    dry = presets.preset("free-fall", "M", 10)
    path.write_text(dry.to_toml())
    assert Scene.load(path).fluid is None


@pytest.mark.parametrize(
    ("changes", "fragments"),
    [
        ({"particles": {"d_p": -1e-3}}, ["particles.d_p", "-0.001", "> 0"]),
        ({"particles": {"d_p": 0.0}}, ["particles.d_p", "0.0", "> 0"]),
        ({"column": {"h_i": 0.0}}, ["column.h_i", "> 0"]),
        ({"fluid": {"rho_f": 3000.0}}, ["fluid.rho_f", "3000.0", "particles.rho_p = 2650.0"]),
        ({"fluid": {"mu_f": 0.0}}, ["fluid.mu_f", "0.0", "> 0"]),
        ({"fluid": {"mu_f": -1e-3}}, ["fluid.mu_f", "-0.001", "> 0"]),
        ({"column": {"l_i": 60.0}}, ["column.l_i", "60.0", "domain.L = 50.0"]),
        ({"column": {"h_i": 20.0}}, ["column.h_i", "20.0", "domain.H"]),
        ({"numerics": {"dt": 5e-6}}, ["numerics.dt", "5e-06", "stability limit", "Rayleigh"]),
        ({"domain": {"L": 51.0}}, ["domain.L", "51.0", "cell_size"]),
    ],
)
def test_invalid_scene_messages(im: Scene, changes: dict, fragments: list[str]) -> None:
    with pytest.raises(SceneError) as info:
        im.replace(**changes)
    for fragment in fragments:
        assert fragment in str(info.value)


def test_unknown_preset_and_field(tmp_path: Path) -> None:
    with pytest.raises(SceneError, match="unknown preset regime 'turbulent'.*free-fall|inertial|viscous"):
        presets.preset("turbulent", "M")
    with pytest.raises(SceneError, match="unknown preset size 'XL'.*L|M|S"):
        presets.preset("inertial", "XL")
    bad = tmp_path / "bad.toml"
    bad.write_text("[particles]\nd_p = 1e-3\ndiameter = 2\n")
    with pytest.raises(SceneError, match=r"unknown field\(s\) \['diameter'\] in \[particles\]"):
        Scene.load(bad)


def test_cli_reports_invalid_preset() -> None:
    result = CliRunner().invoke(app, ["render", "--regime", "turbulent", "--size", "M", "--out", "x"])
    assert result.exit_code == 2
    assert "error: Invalid value for '--regime'" in result.output and "'turbulent' is not one of" in result.output


def test_physics_selection_follows_regime() -> None:
    dry = select_physics(presets.preset("free-fall", "M"))
    assert not dry.fluid and dry.models == ()
    assert "DEM only" in dry.reason
    wet = select_physics(presets.preset("viscous", "M"))
    assert wet.fluid and wet.model_names == ["DiFeliceDrag", "gradPForce", "viscForce", "Archimedes"]
    # A fluid denser relative to the grains brings virtual mass in; a fast, weakly viscous one flags lift.
    light = presets.preset("inertial", "M").replace(particles={"rho_p": 1500.0})
    assert "virtualMassForce" in select_physics(light).model_names
    coarse_water = presets.preset("inertial", "L").replace(fluid={"mu_f": 1e-3})
    assert coarse_water.regime is Regime.INERTIAL
    plan = select_physics(coarse_water)
    assert "MeiLift" not in plan.model_names and "WARNING" in plan.reason and "Re = 55.9" in plan.reason
