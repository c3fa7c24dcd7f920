"""The scene-field reference (docs/reference/scene-fields.md), generated from the Scene definition.

Every field of scene.toml with its type, unit, default, limits, meaning and source, read from the
metadata `definition.described` attaches to it, so the page cannot drift from the code: a test
regenerates it and compares. Write it with

    python -m cfdem_collapse.scene.reference docs/reference/scene-fields.md
"""

from __future__ import annotations

import dataclasses
import sys
import typing
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any

from cfdem_collapse.scene.definition import SECTIONS, Scene, type_name

__all__ = ["FieldEntry", "entries", "markdown"]

INTRO = """\
# Scene fields

A scene is a TOML file: every case folder has its `scene.toml`, `collapse run --scene FILE` runs one, and a
study's `[set]` and `[axes]` name fields by their dotted names (`particles.youngs_modulus`). Lengths in units
of `d_p` are multiples of the mean grain diameter (J19 sec. 3.1 gives the geometry so). A field left out takes
its default; *none* means that the toolkit derives the value (see the meaning). A scene without a `[fluid]`
table is dry. A value outside its limits is refused with an error that names the field, the value and the
limit.

This page is generated from `cfdem_collapse/scene/definition.py`
(`python -m cfdem_collapse.scene.reference docs/reference/scene-fields.md`).
"""


@dataclass(frozen=True)
class FieldEntry:
    """One row of the reference: a scene field and what its metadata says."""

    name: str
    type: str
    unit: str
    default: Any
    limits: str
    meaning: str
    source: str
    invalid: Any


def _entry(name: str, kind: Any, spec: dataclasses.Field[Any]) -> FieldEntry:
    meta = spec.metadata
    if "unit" not in meta:
        raise TypeError(f"scene field {name} has no reference entry: declare it with definition.described()")
    optional = type(None) in typing.get_args(kind)
    shown = "str" if isinstance(kind, type) and issubclass(kind, Enum) else type_name(kind)  # TOML has words
    return FieldEntry(
        name=name,
        type=shown + (" (optional)" if optional else ""),
        unit=meta["unit"],
        default=spec.default,
        limits=meta["limits"],
        meaning=meta["meaning"],
        source=meta["source"],
        invalid=meta["invalid"],
    )


def entries() -> dict[str, list[FieldEntry]]:
    """The fields by section ("" for the scene's own), in the order of the definition."""
    own = [f for f in dataclasses.fields(Scene) if f.name not in SECTIONS]
    hints = typing.get_type_hints(Scene)
    out = {"": [_entry(f.name, hints[f.name], f) for f in own]}
    for section, kind in SECTIONS.items():
        hints = typing.get_type_hints(kind)
        out[section] = [_entry(f"{section}.{f.name}", hints[f.name], f) for f in dataclasses.fields(kind)]
    return out


def _default(value: Any) -> str:
    if value is None:
        return "*none*"
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    if isinstance(value, str):
        return f'`"{value}"`'
    return f"`{value:g}`" if isinstance(value, float) else f"`{value}`"


def _cell(text: str) -> str:
    return text.replace("|", "\\|") or "-"


def markdown() -> str:
    """The reference page: one table per section of scene.toml."""
    docs = {section: (kind.__doc__ or "").strip() for section, kind in SECTIONS.items()}
    blocks = [INTRO]
    for section, rows in entries().items():
        title = f"## `[{section}]`\n\n{docs[section]}" if section else "## Top level"
        if section == "fluid":
            title += " Leave the table out for a dry scene."
        lines = [
            title,
            "",
            "| field | type | unit | default | limits | meaning | source |",
            "|---|---|---|---|---|---|---|",
        ]
        for row in rows:
            cells = [f"`{row.name}`", row.type, row.unit, _default(row.default), row.limits, row.meaning, row.source]
            lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
        blocks.append("\n".join(lines) + "\n")
    return "\n".join(blocks)


def main(argv: list[str]) -> None:
    """Write the page to argv[0], or print it."""
    if argv:
        Path(argv[0]).write_text(markdown())
    else:
        sys.stdout.write(markdown())


if __name__ == "__main__":
    main(sys.argv[1:])
