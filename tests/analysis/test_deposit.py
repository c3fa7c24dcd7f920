"""J19 Fig. 5 on a real dry collapse (the session's LIGGGHTS run): zones by starting position, carried by id."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cfdem_collapse.analysis import deposit
from cfdem_collapse.analysis.series import grains
from cfdem_collapse.analysis.views import TITLE_HEIGHT
from cfdem_collapse.case.paths import DUMP_DIR
from cfdem_collapse.output.dumps import read_frames
from cfdem_collapse.scene.definition import Scene
from tests.analysis.images import count, is_blank, panels, read_png

pytestmark = pytest.mark.solver


@pytest.fixture(scope="module")
def scene(dry_collapse: Path) -> Scene:
    return Scene.load(dry_collapse / "scene.toml")


@pytest.fixture(scope="module")
def result(dry_collapse: Path, scene: Scene) -> deposit.Deposit:
    return deposit.deposit(read_frames(dry_collapse / DUMP_DIR), scene)


def test_dumps_carry_ids_kept_from_first_to_last_frame(dry_collapse: Path, result: deposit.Deposit) -> None:
    frames = list(read_frames(dry_collapse / DUMP_DIR))
    first, last = grains(frames[0]), grains(frames[-1])
    assert "id" in first.columns and len(first) > 500
    assert len(np.unique(first["id"])) == len(first)  # unique
    assert np.array_equal(np.sort(first["id"]), np.sort(last["id"]))  # no grain lost or added
    assert result.initial.step == frames[0].step and result.final.step == frames[-1].step
    assert frames[-1].step > frames[0].step


def test_zones_partition_the_column_in_its_area_fractions(result: deposit.Deposit) -> None:
    zones = result.initial_zone
    assert zones.shape == (len(result.initial),)
    assert set(np.unique(zones)) == {z.value for z in deposit.Zone}  # every grain in exactly one zone
    fractions = np.bincount(zones, minlength=3) / len(zones)
    assert deposit.area_fractions() == pytest.approx([1 / 3, 1 / 3, 1 / 3], abs=1e-12)
    # ~1000 grains: sampling noise ~0.015; the column's grains fill [r, l_i - r] x [r, h_i]
    assert fractions == pytest.approx(deposit.area_fractions(), abs=0.04)


def test_zone_travels_with_its_grain(result: deposit.Deposit, scene: Scene) -> None:
    start = dict(zip(result.initial["id"].astype(int), result.initial_zone, strict=True))
    assert [start[i] for i in result.final["id"].astype(int)] == list(result.final_zone)
    # the zones were computed where the grains started, not where they ended
    assert not np.array_equal(deposit.zone_of(result.final["x"], result.final["y"], scene), result.final_zone)


def test_corner_travels_farthest(result: deposit.Deposit, scene: Scene) -> None:
    """J19 4.1: the collapse fractures from the top-right corner; the grains by the wall's foot barely move."""
    x0 = dict(zip(result.initial["id"].astype(int), result.initial["x"], strict=True))
    dx = result.final["x"] - np.array([x0[i] for i in result.final["id"].astype(int)])
    mean = [dx[result.final_zone == z].mean() for z in deposit.Zone]
    assert mean[0] < mean[1] < mean[2]
    assert mean[0] < scene.d_p < mean[2]


def test_new_or_lost_grains_are_an_error(dry_collapse: Path, scene: Scene) -> None:
    frames = list(read_frames(dry_collapse / DUMP_DIR))
    last = frames[-1]
    one_lost = last.select(last["id"] != grains(last)["id"][0])
    with pytest.raises(ValueError, match="not those of the first"):
        deposit.deposit([frames[0], one_lost], scene)


def test_deposit_png_shows_both_panels_in_zone_colours(dry_collapse: Path) -> None:
    image = read_png(dry_collapse / "figures" / "deposit.png")
    red = tuple(c / 255 for c in deposit.ZONE_COLOUR[deposit.Zone.CORNER])
    for panel in panels(image, 2, skip_top=TITLE_HEIGHT):
        assert not is_blank(panel)
        assert count(panel, red, tolerance=0.25) > 1000  # the corner's grains are in both
