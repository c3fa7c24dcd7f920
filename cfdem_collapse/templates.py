"""The Jinja2 case templates (<repo>/case_templates) and immutable writing of rendered files."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import jinja2

TEMPLATE_DIR = Path(__file__).resolve().parent.parent / "case_templates"


@cache
def environment() -> jinja2.Environment:
    """Strict environment: an undefined template variable is an error, not an empty string."""
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(TEMPLATE_DIR),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
    )


def render(name: str, context: dict) -> str:
    return environment().get_template(name).render(context)


def write_files(rendered: dict[Path, str]) -> list[Path]:
    """Write rendered files; a file already there must hold the same text.

    All targets are checked before anything is written, so a refused render
    leaves the case as it was (a rendered case is immutable).
    """
    for target, text in rendered.items():
        if target.exists() and target.read_text() != text:
            raise FileExistsError(f"{target} exists with different content; refusing to overwrite it")
    for target, text in rendered.items():
        if not target.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(text)
    return list(rendered)
