"""A run's progress line: its ETA waits for a rate worth the name (not the start-up's), and a resumed run's rate
counts from where it started."""

from __future__ import annotations

import pytest

from cfdem_collapse.run.progress import eta


def test_the_eta_waits_for_a_rate_and_counts_from_where_a_resumed_run_started() -> None:
    assert eta(0.0, 1e-6, 1.0, 0.5) is None  # the first reading of a run: start-up, not a rate
    assert eta(0.0, 0.5, 1.0, 10.0) == pytest.approx(10.0)
    assert eta(0.4, 0.7, 1.0, 30.0) == pytest.approx(30.0)  # resumed at 0.4: 0.3 in 30 s, 0.3 to go
    assert eta(0.4, 0.41, 1.0, 30.0) is None
    assert eta(0.0, 1.0, 1.0, 10.0) is None  # at its end
