"""A miniature regime study on the real solvers: the column at h_i = 6 d_p dry (LIGGGHTS) and in water
(built-in coupler), 100x softer than J19's grains; `collapse study analyze` writes the regime signatures."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tests.conftest import collapse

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


@pytest.fixture(scope="module")
def signatures(tmp_path_factory: pytest.TempPathFactory) -> pd.DataFrame:
    folder = tmp_path_factory.mktemp("regimes")
    (folder / "regimes.toml").write_text(SPEC)
    run = collapse("study", "run", str(folder / "regimes.toml"), "--out", str(folder / "study"), "--jobs", "2")
    assert run.returncode == 0, run.stdout + run.stderr
    analyzed = collapse("study", "analyze", str(folder / "study"))
    assert analyzed.returncode == 0, analyzed.stdout + analyzed.stderr
    return pd.read_csv(folder / "study" / "signatures.csv").set_index("regime")


def test_the_fluid_takes_energy_from_the_collapse(signatures: pd.DataFrame) -> None:
    """J19 Fig. 8: the inertial column's E_kx^p peaks lower than the dry one's (about half at h_i = 30 d_p)."""
    assert signatures.loc["free-fall", "Ekx_peak_over_free_fall"] == 1.0
    ratio = signatures.loc["inertial", "Ekx_peak_over_free_fall"]
    assert 0.05 < ratio < 0.9, signatures
    assert (
        signatures.loc["inertial", "J19_higher_peak"] == "Ekx_p" and signatures.loc["free-fall", "J19_t_arrest"] == 3.5
    )
    assert np.isfinite(signatures.loc["free-fall", "t_arrest"])  # the dry column came to rest within its run
