"""What accuracy costs: each member's error against the reference, the Pareto front, the cheapest setting.

Error of a member (J19 Fig. 7's measure of the deposit, relative to the reference's runout R_ref =
(x_f - l_i)/l_i at its end):

    error = max(|R - R_ref|, max_t |R(t) - R_ref(t)|) / R_ref

i.e. the final runout and the largest difference of the front's curve, both as a fraction of the
reference's runout. Cost: the member's CPU time (packing + release, every rank) over the reference's, so
members that shared a loaded machine compare fairly. The Pareto front holds the members no other member
beats in both error and cost.
"""

from __future__ import annotations

import math

import pandas as pd

from cfdem_collapse.errors import StudyError

__all__ = ["FIDELITY_TOLERANCE", "cheapest_within", "with_accuracy"]

#: The tolerance the issue asks about and the figures draw: within 5% of the reference.
FIDELITY_TOLERANCE = 0.05


def with_accuracy(table: pd.DataFrame, reference: str) -> pd.DataFrame:
    """`table` (study.csv rows) with error, cost_fraction and pareto for the finished members."""
    rows = table.set_index("id", drop=False)
    if reference not in rows.index or rows.loc[reference, "state"] != "finished":
        return table
    ref = rows.loc[reference]
    runout = float(ref["runout"])
    out = table.copy()
    done = out["state"] == "finished"
    final = (out["runout"] - runout).abs()
    out.loc[done, "error"] = (pd.concat([final, out["max_diff_runout"]], axis=1).max(axis=1) / runout)[done]
    out.loc[done, "cost_fraction"] = out.loc[done, "cpu_time"] / float(ref["cpu_time"])
    out["pareto"] = False
    best = math.inf
    for i in out[done].sort_values(["cost_fraction", "error"]).index:
        if out.loc[i, "error"] < best:
            out.loc[i, "pareto"] = True
            best = out.loc[i, "error"]
    return out


def cheapest_within(table: pd.DataFrame, tolerance: float, reference: str | None) -> pd.Series:
    """The finished member of lowest cost whose error is at most `tolerance` (0.05 = 5%) of `reference`.

    Only members of the reference's regime compete (a study over regimes, like stiffness, compares
    each with its own: another regime's runout is no approximation of the reference's).
    """
    if "error" not in table:
        raise StudyError(
            f"no error to choose by: its reference {reference} has not finished (the study says where it stops)"
        )
    if "regime" in table and "reference" in table:
        regime = table.loc[table["id"] == table["reference"], "regime"]
        table = table[table["regime"] == regime.iloc[0]] if len(regime) else table
    good = table[(table["state"] == "finished") & (table["error"] <= tolerance)]
    if good.empty:
        raise StudyError(f"no member is within {tolerance:.0%} of the reference (smallest error "
                         f"{table['error'].min():.1%})")  # fmt: skip
    return good.sort_values("cost_fraction").iloc[0]
