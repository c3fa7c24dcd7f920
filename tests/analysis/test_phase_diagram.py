"""J19 Fig. 1: the data the phase diagram plots (markers, shading, boundaries) and `collapse scale --plot`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from cfdem_collapse.analysis import phase_diagram as diagram
from cfdem_collapse.cli import app
from cfdem_collapse.scene.presets import preset
from cfdem_collapse.scene.scaling import CASSAR, COURRECH_DU_PONT, Regime, classify
from tests.analysis.images import is_blank, read_png

#: J19 designed its nine cases to lie in the regime of their letter (section 3.2, Fig. 1).
BY_LETTER = {"F": Regime.FREE_FALL, "I": Regime.INERTIAL, "V": Regime.VISCOUS}


def test_table1_markers_are_coloured_by_the_regime_they_lie_in() -> None:
    markers = diagram.table1_markers()
    assert [m.label for m in markers] == ["FL", "FM", "FS", "IL", "IM", "IS", "VL", "VM", "VS"]
    for m in markers:
        assert m.regime is BY_LETTER[m.label[0]] is classify(m.st, m.r_rho), m.label
        assert m.colour == diagram.MARKER_COLOUR[m.regime]
        assert m.shape == diagram.TABLE1_SHAPE[m.label[0]]
    assert len({diagram.MARKER_COLOUR[g] for g in Regime}) == 3  # one colour per regime


def test_shading_under_each_marker_is_its_regime() -> None:
    """The shaded image's pixel nearest each marker (log axes) has the marker's regime."""
    markers = diagram.table1_markers() + diagram.scene_markers([preset("viscous", "L", 10)])
    st_range, r_range = diagram.axis_ranges(markers)
    st, r, shade = diagram.shading(st_range, r_range)
    order = list(Regime)
    for m in markers:
        col = int(np.argmin(np.abs(np.log(st) - np.log(m.st))))
        row = int(np.argmin(np.abs(np.log(r) - np.log(m.r_rho))))
        assert order[shade[row, col]] is m.regime, m.label
    assert set(np.unique(shade)) == {0, 1, 2}  # all three regimes are on the diagram


@pytest.mark.parametrize("boundaries", [COURRECH_DU_PONT, CASSAR], ids=["courrech", "cassar"])
def test_boundary_lines_separate_two_regimes(boundaries) -> None:
    """A point just either side of the middle of each drawn segment lies in different regimes."""
    segments = diagram.boundary_segments(boundaries, diagram.ST_RANGE, diagram.R_RHO_RANGE)
    for (x0, x1), (y0, y1) in segments:
        a, b = np.log([x0, y0]), np.log([x1, y1])
        middle, along = (a + b) / 2, b - a
        normal = np.array([-along[1], along[0]]) / np.hypot(*along)
        sides = [np.exp(middle + s * 0.05 * normal) for s in (-1, 1)]
        left, right = (classify(p[0], p[1], boundaries) for p in sides)
        assert left is not right, ((x0, x1), (y0, y1))
    corner = [(seg[0][0], seg[1][0]) for seg in segments[:2]]
    assert corner[0] == corner[1] == (boundaries.st, boundaries.r_rho)  # the lines meet at (St, r_rho)


def test_dry_scene_is_placed_with_air() -> None:
    (star,) = diagram.scene_markers([preset("free-fall", "M", 10)])
    fm = next(m for m in diagram.table1_markers() if m.label == "FM")
    assert star.shape == diagram.SCENE_SHAPE
    assert (star.st, star.r_rho, star.regime) == pytest.approx((fm.st, fm.r_rho, fm.regime))


def test_scale_plot_draws_and_never_overwrites(tmp_path: Path) -> None:
    path = tmp_path / "fig1.png"
    runner = CliRunner()
    args = ["scale", "--d-p", "2e-3", "--mu-f", "3e-3", "--rho-f", "1000", "--plot", str(path)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert f"wrote {path}" in result.output
    assert not is_blank(read_png(path))
    before = path.read_bytes()
    again = runner.invoke(app, args)
    assert again.exit_code == 2 and "exists" in again.output
    assert path.read_bytes() == before
    # JSON stays parseable on stdout with a plot (the note goes to stderr)
    other = tmp_path / "fig1.svg"
    result = CliRunner().invoke(app, ["scale", "--format", "json", "--plot", str(other)])
    assert result.exit_code == 0, result.output
    assert [row["id"] for row in json.loads(result.stdout)][:3] == ["FL", "FM", "FS"]
    assert other.read_text().startswith("<?xml")
