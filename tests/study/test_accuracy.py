"""cheapest_within on study tables: which members compete with the reference."""

from __future__ import annotations

import pandas as pd

from cfdem_collapse.study.accuracy import cheapest_within


def test_only_members_of_the_references_regime_compete() -> None:
    """A study over regimes (stiffness): a cheap viscous run near the dry runout is no dry approximation."""
    table = pd.DataFrame(
        {
            "id": ["FM-E1", "FM-E0.1", "VM-E1"],
            "regime": ["free-fall", "free-fall", "viscous"],
            "reference": "FM-E1",
            "state": "finished",
            "error": [0.0, 0.04, 0.01],
            "cost_fraction": [1.0, 0.3, 0.1],
        }
    )
    assert cheapest_within(table, 0.05, "FM-E1")["id"] == "FM-E0.1"
    assert cheapest_within(table.assign(regime="free-fall"), 0.05, "FM-E1")["id"] == "VM-E1"  # one regime: the cheapest
    assert cheapest_within(table, 0.01, "FM-E1")["id"] == "FM-E1"  # nothing cheaper of its regime: the reference itself
