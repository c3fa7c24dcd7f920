"""The Jinja2 case templates and immutable writing of rendered files.

The templates live at the top of the repository (case_templates/); the wheel
carries them as the package resource cfdem_collapse/case_templates
(pyproject.toml: hatch force-include). An editable install or a source
checkout has no such resource and reads the repository's folder.
"""

from __future__ import annotations

import dataclasses
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

import jinja2

from cfdem_collapse.errors import CaseExistsError

__all__ = ["TEMPLATE_DIR", "environment", "render", "template_vars", "write_files"]


def _template_dir() -> Path:
    packaged = resources.files("cfdem_collapse") / "case_templates"
    if packaged.is_dir():
        return Path(str(packaged))
    return Path(__file__).resolve().parents[2] / "case_templates"


TEMPLATE_DIR = _template_dir()


@cache
def environment() -> jinja2.Environment:
    """Strict environment: an undefined template variable is an error, not an empty string."""
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(TEMPLATE_DIR),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
    )


def template_vars(plan: Any) -> dict[str, Any]:
    """A plan dataclass as template variables: its fields, shallow (nested plans keep their attributes)."""
    return {f.name: getattr(plan, f.name) for f in dataclasses.fields(plan)}


def render(name: str, variables: dict[str, Any]) -> str:
    """Render the template `name` (relative to TEMPLATE_DIR) with `variables`."""
    return environment().get_template(name).render(variables)


def write_files(rendered: dict[Path, str]) -> list[Path]:
    """Write rendered files; a file already there must hold the same text.

    All targets are checked before anything is written, so a refused render
    leaves the case as it was (a rendered case is immutable): CaseExistsError.
    """
    for target, text in rendered.items():
        if target.exists() and target.read_text() != text:
            raise CaseExistsError(f"{target} exists with different content; refusing to overwrite it", path=target)
    for target, text in rendered.items():
        if not target.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(text)
    return list(rendered)
