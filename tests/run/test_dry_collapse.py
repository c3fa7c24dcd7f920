"""A real dry collapse on Debian's LIGGGHTS: render, run, analyse, and check the physics.

The scene is the FM preset (d_p = 1 mm, the paper's contact parameters but E x0.1 = 2.5e7 Pa)
at h_i = l_i = 10 d_p: the session's `dry_collapse` fixture (tests/conftest.py).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import cfdem_collapse
from cfdem_collapse.analysis.series import PROFILE_DX, grains, profile
from cfdem_collapse.case.paths import DUMP_DIR
from cfdem_collapse.case.render import dem_plan
from cfdem_collapse.cli import app
from cfdem_collapse.output.dumps import read_frames
from cfdem_collapse.output.packing_log import packed_column
from cfdem_collapse.scene.definition import Scene

pytestmark = pytest.mark.solver


@pytest.fixture(scope="module")
def case(dry_collapse: Path) -> Path:
    return dry_collapse


@pytest.fixture(scope="module")
def scene(case: Path) -> Scene:
    return Scene.load(case / "scene.toml")


@pytest.fixture(scope="module")
def series(case: Path) -> pd.DataFrame:
    return pd.read_csv(case / "post" / "series.csv")


def test_outputs_and_manifest(case: Path, scene: Scene, series: pd.DataFrame) -> None:
    assert list(series.columns[:6]) == ["t", "x_f", "y_t", "Ekx_p", "Eky_p", "E0"]
    assert series["t"].iloc[-1] == pytest.approx(scene.end_time, rel=0.05)
    for name in ("front_position", "top_height", "kinetic_energy", "deposit_profile"):
        assert (case / "figures" / f"{name}.png").stat().st_size > 10_000
    manifest = json.loads((case / "manifest.json").read_text())
    assert manifest["status"] == "finished"
    assert manifest["versions"]["liggghts"].startswith("LIGGGHTS-PUBLIC 3.8")
    assert manifest["versions"]["cfdem_collapse"] == cfdem_collapse.__version__
    assert "openfoam" not in manifest["versions"]  # a dry scene runs no OpenFOAM utility
    assert [c["name"] for c in manifest["commands"]] == ["packing", "release"]
    assert all(c["exit_status"] == 0 and c["wall_time"] > 0 for c in manifest["commands"])
    # one LIGGGHTS process per command: its CPU time is at most its wall time
    assert all(0 < c["cpu_time"] <= c["wall_time"] + 0.5 for c in manifest["commands"])
    assert manifest["cpu_time"] == pytest.approx(sum(c["cpu_time"] for c in manifest["commands"]))
    assert not (case / "CFD").exists()  # a dry scene gets no fluid mesh


def test_packing_is_a_column_of_the_right_size(case: Path, scene: Scene) -> None:
    first = grains(next(read_frames(case / DUMP_DIR)))
    d = scene.d_p
    y = first["y"] - scene.particles.d_b * d
    assert first["x"].max() < scene.l_i
    assert y.max() < scene.h_i and y.max() > scene.h_i - 1.5 * d
    volume = np.sum(4 / 3 * np.pi * first["radius"] ** 3)
    solid_fraction = volume / (scene.l_i * scene.h_i * scene.size[2])
    assert 0.50 < solid_fraction < 0.64  # J19: ~0.56
    column = packed_column(case)  # what the packing log reports is what the release run starts from
    assert column is not None and column.grains == len(first)
    assert column.phi == pytest.approx(solid_fraction, rel=1e-6)
    assert np.abs(first["vx"]).max() < 1e-6  # released from rest
    # Base grains never move.
    base = [f.select(f["type"] == 2) for f in read_frames(case / DUMP_DIR)]
    if len(base[0]):
        assert np.array_equal(base[0]["x"], base[-1]["x"])


def test_packing_stops_once_at_rest(case: Path, scene: Scene) -> None:
    """Settling ends when the rms grain speed is below REST_SPEED_FRACTION sqrt(g d_p), before its cap."""
    plan = dem_plan(scene)
    log = (case / "logs" / "packing.log").read_text()
    settled = re.search(r"^SETTLED ke=(\S+) steps=(\d+)", log, re.MULTILINE)
    relaxed = re.search(r"^RELAXED ke=(\S+) steps=(\d+)", log, re.MULTILINE)
    assert settled and relaxed
    assert plan.n_settle_min_steps < int(settled.group(2)) < plan.n_settle_steps
    assert int(relaxed.group(2)) - int(settled.group(2)) < plan.n_relax_steps
    column_mass = scene.particles.rho_p * packed_column(case).phi * scene.l_i * scene.h_i * scene.size[2]
    assert float(relaxed.group(1)) < 0.5 * column_mass * plan.rest_speed**2


def test_particle_count_conserved(series: pd.DataFrame) -> None:
    assert series["n_p"].nunique() == 1 and series["n_p"].iloc[0] > 500


def test_front_advances_monotonically(series: pd.DataFrame, scene: Scene) -> None:
    retreat = np.maximum.accumulate(series["x_f"].to_numpy()) - series["x_f"].to_numpy()
    assert retreat.max() <= scene.d_p
    assert series["x_f"].iloc[0] == pytest.approx(scene.l_i, abs=scene.d_p)


def test_top_falls(series: pd.DataFrame, scene: Scene) -> None:
    y_t = series["y_t"].to_numpy()
    assert y_t[0] == pytest.approx(scene.h_i, abs=scene.d_p)
    assert y_t[-1] < y_t[0] - scene.d_p  # the column top comes down by more than a grain
    # and never climbs back by more than the measure's own step: the top is the highest grain in the dense
    # cells at the wall (series.profile), whose top cell (PROFILE_DY = 1 d_p) flips as grains rattle
    assert np.all(np.diff(y_t) < 1.5 * scene.d_p)


def test_profile_reaches_the_wall_in_a_loose_column(case: Path, scene: Scene) -> None:
    """The flow depth next to the wall x = 0 is the column's height, also in a loose packing.

    The released column thinned at random to a solid fraction of ~0.45 (the viscous columns pack
    near 0.5): the profile's averaging window must not count the wall's outside as empty, which
    would halve the wall column's solid fraction below SOLID_FRACTION_THRESHOLD and cut y_t there
    (the viscous 10 d_p columns read y_t ~ h_i / 2 at release)."""
    first = grains(next(read_frames(case / DUMP_DIR)))
    volume = np.sum(4 / 3 * np.pi * first["radius"] ** 3)
    solid_fraction = volume / (scene.l_i * scene.h_i * scene.size[2])
    keep = np.random.default_rng(7).random(len(first)) < 0.45 / solid_fraction
    loose = first.select(keep)
    d = scene.d_p
    for frame in (first, loose):
        column = profile(frame, scene)
        wall = column.h[: round(scene.l_i / (PROFILE_DX * d)) - 1]  # the columns inside the initial column
        assert np.all(np.abs(wall - scene.h_i) <= d)
        assert column.top == pytest.approx(scene.h_i, abs=d)


def test_energy_rises_then_dissipates_below_potential(series: pd.DataFrame) -> None:
    ek = (series["Ekx_p"] + series["Eky_p"]).to_numpy()
    peak = int(np.argmax(ek))
    assert 0 < peak < len(ek) - 1
    assert ek[-1] < 0.01 * ek[peak]
    assert np.all(ek < series["E0"].to_numpy())
    # Dry collapse: the horizontal energy peak exceeds the vertical one (J19 Fig. 8a).
    assert series["Ekx_p"].max() > series["Eky_p"].max()


def test_runout_in_dry_band(series: pd.DataFrame, scene: Scene) -> None:
    """Final runout of an aspect-ratio-1 dry column: (x_f - l_i)/l_i ~ 1.2 a (Lube et al. 2005,
    Lajeunesse et al. 2005); J19 Fig. 7a ends near 1. A 0.6-2.0 band allows for the coarse column."""
    assert scene.column.aspect_ratio == 1
    runout = (series["x_f"].iloc[-1] - scene.l_i) / scene.l_i
    assert 0.6 < runout < 2.0


def test_second_run_refuses_without_force(case: Path) -> None:
    result = CliRunner().invoke(app, ["run", str(case)])
    assert result.exit_code == 2
    assert "finished run" in result.output and "--force" in result.output
