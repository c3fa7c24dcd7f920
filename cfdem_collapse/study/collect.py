"""One row per member: its varied values, state, costs and metrics -> study.csv and study.parquet.

Costs come from the member's manifest.json (wall time of each stage `collapse
run` recorded, summed over attempts; DEM steps), the packed column's solid
fraction from its packing log (output/packing_log.py), metrics from
post/series.csv (metrics.py); the reference member's series gives the largest
differences, and error / cost_fraction / pareto (accuracy.py).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pandas as pd

from cfdem_collapse.files import replacing
from cfdem_collapse.output.packing_log import packed_column
from cfdem_collapse.scene.physics import select_physics
from cfdem_collapse.study.accuracy import with_accuracy
from cfdem_collapse.study.folder import PROFILES, SERIES, MemberState, State, member_dir, read_manifest
from cfdem_collapse.study.members import Member
from cfdem_collapse.study.metrics import deposit_fronts, difference_to_reference, member_metrics

__all__ = ["ID_COLUMNS", "read_series", "study_table", "write_table"]

#: Columns that identify a member and its run; everything after them depends on the run's numbers.
ID_COLUMNS = ["id", "state", "note"]


def _costs(manifest: dict[str, Any], member: Member) -> dict[str, Any]:
    """Wall and CPU time per stage (s; CPU of every rank, so a loaded machine does not inflate it), DEM and
    CFD steps, ranks, engine, and the run it was copied from if it was."""
    assert member.scene is not None
    row: dict[str, Any] = {"engine": manifest.get("engine"), "n_procs": member.scene.numerics.n_procs}
    if "reused_from" in manifest:  # copied from another study (reuse.py): the costs are that run's
        row["reused_from"] = manifest["reused_from"]
    for command in manifest.get("commands", []):
        for clock in ("wall", "cpu"):
            key = f"{clock}_{command['name']}"
            row[key] = row.get(key, 0.0) + float(command.get(f"{clock}_time", 0.0))
    row["wall_time"] = manifest.get("wall_time", math.nan)
    row["cpu_time"] = manifest.get("cpu_time", math.nan)
    row["dem_steps"] = manifest.get("n_steps", member.scene.n_steps)
    fluid = select_physics(member.scene).fluid
    row["cfd_steps"] = math.ceil(row["dem_steps"] / member.scene.numerics.coupling_interval) if fluid else 0
    return row


def read_series(study: Path, member: Member) -> pd.DataFrame:
    """A member's post/series.csv."""
    return pd.read_csv(member_dir(study, member.id) / SERIES)


def study_table(study: Path, states: list[MemberState], reference: str | None) -> pd.DataFrame:
    """The study's table, one row per member in spec order."""
    finished = {s.member.id: s.member for s in states if s.state is State.FINISHED}
    ref = finished.get(reference) if reference else None
    ref_series = read_series(study, ref) if ref is not None else None
    rows = []
    for s in states:
        member = s.member
        row: dict[str, Any] = {"id": member.id, **member.values, "state": s.state.value, "note": s.note}
        if member.scene is not None:
            row.update(_costs(read_manifest(member_dir(study, member.id)), member))
            column = packed_column(member_dir(study, member.id))
            if column is not None:
                row.update(phi=column.phi, phi_core=column.phi_core)
        if member.id in finished:
            assert member.scene is not None
            series = read_series(study, member)
            row["grains"] = int(series["n_p"].iloc[0])
            row.update(member_metrics(series, member.scene))
            profiles = member_dir(study, member.id) / PROFILES
            if profiles.is_file():
                row.update(deposit_fronts(pd.read_csv(profiles), member.scene))
            if ref is not None and ref_series is not None and ref.scene is not None:
                row["reference"] = ref.id
                row.update(difference_to_reference(series, member.scene, ref_series, ref.scene))
        rows.append(row)
    table = pd.DataFrame(rows)
    return with_accuracy(table, ref.id) if ref is not None else table


def write_table(study: Path, table: pd.DataFrame) -> list[Path]:
    """study.csv and study.parquet (pyarrow)."""
    with replacing(study / "study.csv") as temporary:
        table.to_csv(temporary, index=False)
    with replacing(study / "study.parquet") as temporary:
        table.to_parquet(temporary, index=False)
    return [study / "study.csv", study / "study.parquet"]
