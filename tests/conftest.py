"""Fixtures shared by several test folders."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from cfdem_collapse.cli import app

#: h_i / d_p of the shared dry collapse (about a minute of LIGGGHTS on one core).
DRY_RESOLUTION = 10


@pytest.fixture(scope="session")
def dry_collapse(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The FM preset at h_i = 10 d_p run on Debian's LIGGGHTS and analysed, both through the CLI.

    ~1000 grains on a base of ~570. Run once per session: tests/run checks the
    run and its series, tests/analysis the figures made from it. Tests must
    not write into it (copy it first).
    """
    case = tmp_path_factory.mktemp("dry") / "FM"
    runner = CliRunner()
    args = ["run", "--regime", "free-fall", "--size", "M", "--resolution", str(DRY_RESOLUTION), "--out", str(case)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    result = runner.invoke(app, ["analyze", str(case)])
    assert result.exit_code == 0, result.output
    return case
