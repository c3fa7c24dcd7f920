"""A miniature regime study on the real solvers: the column at h_i = 6 d_p dry (LIGGGHTS) and in water
(built-in coupler), 100x softer than J19's grains; `collapse study analyze` writes the regime signatures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.conftest import collapse

pytestmark = pytest.mark.solver

SPEC = """\
name = "regimes"
[base]
size = "M"
resolution = 6
[set]
particles.youngs_modulus = 2.5e6
numerics.n_frames = 20
[axes]
regime = ["free-fall", "inertial"]
"""


#: The inertial member of SPEC under another id (its field given per member instead of in [set]).
AGAIN = """\
name = "inertial-again"
[base]
regime = "inertial"
size = "M"
resolution = 6
[set]
particles.youngs_modulus = 2.5e6
[[members]]
numerics.n_frames = 20
"""


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("regimes")
    (folder / "regimes.toml").write_text(SPEC)
    run = collapse("study", "run", str(folder / "regimes.toml"), "--out", str(folder / "study"), "--jobs", "2")
    assert run.returncode == 0, run.stdout + run.stderr
    analyzed = collapse("study", "analyze", str(folder / "study"))
    assert analyzed.returncode == 0, analyzed.stdout + analyzed.stderr
    return folder / "study"


@pytest.fixture(scope="module")
def signatures(study: Path) -> pd.DataFrame:
    return pd.read_csv(study / "signatures.csv").set_index("regime")


def test_the_fluid_takes_energy_from_the_collapse(signatures: pd.DataFrame) -> None:
    """J19 Fig. 8: the inertial column's E_kx^p peaks lower than the dry one's (about half at h_i = 30 d_p)."""
    assert signatures.loc["free-fall", "Ekx_peak_over_free_fall"] == 1.0
    ratio = signatures.loc["inertial", "Ekx_peak_over_free_fall"]
    assert 0.05 < ratio < 0.9, signatures
    assert (
        signatures.loc["inertial", "J19_higher_peak"] == "Ekx_p" and signatures.loc["free-fall", "J19_t_arrest"] == 3.5
    )
    assert np.isfinite(signatures.loc["free-fall", "t_arrest"])  # the dry column came to rest within its run


def test_a_copied_coupled_run_stays_its_members(study: Path, tmp_path: Path) -> None:
    """--reuse copies the run's outputs; the rendered inputs, which name the scene, stay the member's."""
    spec = tmp_path / "again.toml"
    spec.write_text(AGAIN)
    out = tmp_path / "again"
    first = collapse("study", "run", str(spec), "--out", str(out), "--reuse", str(study))
    assert first.returncode == 0 and "0 to run" in first.stderr, first.stderr
    member = out / "members" / "IM-r6-n_frames20"
    assert "scene IM-r6-n_frames20 " in (member / "Allrun").read_text()  # not the source's IM-r6
    assert (member / "CFD" / "constant" / "polyMesh" / "points").exists()  # the run's mesh came along
    again = collapse("study", "run", str(spec), "--out", str(out))  # the folder holds this study's members
    assert again.returncode == 0 and "0 to run" in again.stderr, again.stderr
