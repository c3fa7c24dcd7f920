"""The generated references cannot go stale: the committed scene-field and CLI pages equal what the code
generates now, and every limit the scene-field page states is one the scene's validation enforces."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from cfdem_collapse.errors import SceneError
from cfdem_collapse.scene.definition import Scene
from cfdem_collapse.scene.reference import entries, markdown

DOCS = Path(__file__).resolve().parents[2] / "docs" / "reference"
TYPER = Path(sys.executable).with_name("typer")
REGENERATE = "regenerate it with `make docs-reference`"


def test_the_committed_scene_field_page_is_the_generated_one() -> None:
    assert (DOCS / "scene-fields.md").read_text() == markdown(), REGENERATE


def test_the_committed_cli_page_is_the_generated_one(tmp_path: Path) -> None:
    page = tmp_path / "cli.md"
    generate = [str(TYPER), "cfdem_collapse.cli", "utils", "docs", "--name", "collapse", "--title", "Command line"]
    subprocess.run([*generate, "--output", str(page)], check=True, capture_output=True)
    assert (DOCS / "cli.md").read_text() == page.read_text(), REGENERATE


REFUSED = [(row.name, row.invalid) for rows in entries().values() for row in rows if row.invalid is not None]


@pytest.mark.parametrize(("name", "value"), REFUSED, ids=[name for name, _ in REFUSED])
def test_each_field_refuses_the_value_its_limits_exclude(name: str, value: object) -> None:
    section, field = name.split(".")
    with pytest.raises(SceneError) as refused:
        Scene().replace(**{section: {field: value}})
    assert refused.value.field == name, refused.value
    assert repr(value) in str(refused.value)


def test_every_field_has_a_meaning_a_unit_and_a_refused_value_where_it_has_limits() -> None:
    for rows in entries().values():
        for row in rows:
            assert row.meaning and row.unit, row.name
            assert not row.limits or row.invalid is not None, f"{row.name}: limits without a refused value"
