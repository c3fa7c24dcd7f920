"""manifest.json: the record of a case's runs (scene, versions, seed, commands, wall and CPU times, status)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cfdem_collapse.case.paths import CasePaths
from cfdem_collapse.files import write_text

__all__ = ["Manifest"]


@dataclass
class Manifest:
    """The record of a case's runs (manifest.json)."""

    path: Path
    data: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def open(cls, case: Path) -> Manifest:
        path = CasePaths(case).manifest
        return cls(path, json.loads(path.read_text()) if path.exists() else {})

    def save(self) -> None:
        write_text(self.path, json.dumps(self.data, indent=2, default=str))

    @property
    def status(self) -> str | None:
        return self.data.get("status")
