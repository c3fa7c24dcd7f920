"""The packed column's numbers from the packing run's log (DEM/in.liggghts_init prints them).

    TRIMMED n_column=<grains> phi=<bulk solid fraction> phi_core=<solid fraction 2 d_p inside the faces>

phi is the grains' volume over l_i h_i W, the measure J19 (section 3.1) gives as ~0.56; phi_core leaves out
the wall layers, where grains pack looser. A run's packing may have been attempted more than once
(logs/packing.log, packing.1.log, ...): the last log that reached the trim counts.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from cfdem_collapse.case.paths import CasePaths

__all__ = ["PackedColumn", "packed_column"]

_TRIMMED = re.compile(r"^TRIMMED n_column=(\d+) phi=(\S+) phi_core=(\S+)", re.MULTILINE)


@dataclass(frozen=True)
class PackedColumn:
    """The packing log's TRIMMED line: grains in the column, its bulk solid fraction and that 2 d_p inside its faces."""

    grains: int
    phi: float
    phi_core: float


def packed_column(case: Path) -> PackedColumn | None:
    """The packed column of `case`, or None while no packing log has reached the trim."""
    logs = CasePaths(case).logs
    attempts = sorted(logs.glob("packing*.log"), key=lambda p: p.stat().st_mtime)
    for log in reversed(attempts):
        found = _TRIMMED.findall(log.read_text(errors="replace"))
        if found:
            grains, phi, phi_core = found[-1]
            return PackedColumn(int(grains), float(phi), float(phi_core))
    return None
