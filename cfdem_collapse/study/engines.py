"""The built-in coupler against CFDEMcoupling's cfdemSolverPiso: members that differ only in their engine.

Where a study varies ``engine`` (an axis: ``engine = ["builtin", "cfdem"]``), each built-in member is paired
with the cfdem member of the same other values (same scene, same packing script and seed, same rendered
couplingProperties) and compared on J19's measures (Figs. 7-8): the final runout (x_f - l_i)/l_i and top
(y_t - h_i)/h_i, the arrest time and t_95 (metrics.py), the peaks of the grains' and the fluid's kinetic
energies over E_0 (eqs. 25-26), and the largest difference of the runout and top curves over the common
time range (metrics.difference_to_reference, the cfdem member as reference). Each relative difference is
held against `TOLERANCES`; engines.csv has one row per pair and quantity, figures/engines.png the curves.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from cfdem_collapse.analysis.series import normalized  # noqa: E402
from cfdem_collapse.files import replacing, save_figure
from cfdem_collapse.study.collect import read_series  # noqa: E402
from cfdem_collapse.study.folder import MemberState, State  # noqa: E402
from cfdem_collapse.study.metrics import difference_to_reference  # noqa: E402
from cfdem_collapse.study.spec import ENGINE_AXIS  # noqa: E402

__all__ = ["TOLERANCES", "analyze", "pairs", "compare"]

#: Relative tolerance of each quantity, |builtin - cfdem| / |cfdem| (curves: absolute, in l_i or h_i). Two
#: discretisations of the same equations on the same mesh (a staggered MAC grid against OpenFOAM's collocated
#: cells with Rhie-Chow fluxes) and the same DEM: the runout and times to 5%, the energy peaks, which depend
#: on the flow through the packed column's pores, to 10%; the curves to 0.05 l_i (1.5 grains at the 30 d_p
#: column's front).
TOLERANCES: dict[str, float] = {
    "runout": 0.05,
    "top": 0.05,
    "t_arrest": 0.05,
    "t_95": 0.05,
    "peak_Ekx_p": 0.10,
    "peak_Eky_p": 0.10,
    "peak_Ekx_f": 0.10,
    "peak_Eky_f": 0.10,
    "max_diff_runout": 0.05,
    "max_diff_top": 0.05,
}
#: Quantities compared by their absolute value (curve differences), not relative to cfdem's.
ABSOLUTE = ("max_diff_runout", "max_diff_top")


def _key(values: dict[str, Any]) -> str:
    return repr(sorted((k, v) for k, v in values.items() if k != ENGINE_AXIS))


def pairs(states: list[MemberState]) -> list[tuple[MemberState, MemberState]]:
    """(builtin, cfdem) finished members with the same values of every axis but the engine."""
    by_engine: dict[str, dict[str, MemberState]] = {"builtin": {}, "cfdem": {}}
    for s in states:
        engine = s.member.values.get(ENGINE_AXIS)
        if s.state is State.FINISHED and s.member.scene is not None and engine in by_engine:
            by_engine[engine][_key(s.member.values)] = s
    return [(b, by_engine["cfdem"][k]) for k, b in by_engine["builtin"].items() if k in by_engine["cfdem"]]


def compare(study: Path, table: pd.DataFrame, builtin: MemberState, cfdem: MemberState) -> list[dict[str, Any]]:
    """One row per quantity of a pair: both values, the difference and whether it is within its tolerance."""
    metrics = table.set_index("id")
    a, b = metrics.loc[builtin.member.id], metrics.loc[cfdem.member.id]
    assert builtin.member.scene is not None and cfdem.member.scene is not None
    curves = difference_to_reference(
        read_series(study, builtin.member), builtin.member.scene, read_series(study, cfdem.member), cfdem.member.scene
    )
    rows = []
    for quantity, tolerance in TOLERANCES.items():
        if quantity in ABSOLUTE:
            ours, theirs, difference = curves[quantity], 0.0, curves[quantity]
        elif quantity in a and quantity in b:
            ours, theirs = float(a[quantity]), float(b[quantity])
            difference = (ours - theirs) / abs(theirs) if theirs else math.nan
        else:
            continue
        rows.append({
            "builtin": builtin.member.id, "cfdem": cfdem.member.id, "quantity": quantity,
            "builtin_value": ours, "cfdem_value": theirs, "difference": difference,
            "relative": quantity not in ABSOLUTE, "tolerance": tolerance,
            "within": bool(abs(difference) <= tolerance) if not math.isnan(difference) else False,
        })  # fmt: skip
    return rows


def figure(study: Path, found: list[tuple[MemberState, MemberState]], path: Path) -> Path:
    """Front, top and the grains' energies of each pair against t/t_regime: built-in solid, cfdem dashed."""
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), constrained_layout=True)
    for i, pair in enumerate(found):
        colour = f"C{i}"
        for s, style in zip(pair, ("-", "--"), strict=True):
            assert s.member.scene is not None
            norm = normalized(read_series(study, s.member), s.member.scene)
            label = s.member.id
            axes[0].plot(norm["t"], norm["x_f"], style, color=colour, label=label, lw=1.2)
            axes[1].plot(norm["t"], norm["y_t"], style, color=colour, lw=1.2)
            axes[2].plot(norm["t"], norm["Ekx_p"], style, color=colour, lw=1.2)
            axes[2].plot(norm["t"], norm["Eky_p"], style, color=colour, lw=0.6)
    for ax, label in zip(axes, ("$(x_f - l_i)/l_i$", "$(y_t - h_i)/h_i$", "$E_{kx}^p/E_0$ (thick), $E_{ky}^p/E_0$"),
                         strict=True):  # fmt: skip
        ax.set_xlabel("$t/t_{regime}$")
        ax.set_ylabel(label)
    axes[0].legend(fontsize=6, frameon=False)
    fig.suptitle("built-in coupler (solid) against cfdemSolverPiso (dashed), same scenes", fontsize=9)
    save_figure(fig, path)
    plt.close(fig)
    return path


def analyze(study: Path, table: pd.DataFrame, states: list[MemberState]) -> list[Path]:
    """engines.csv and figures/engines.png, where the study has finished builtin/cfdem pairs."""
    found = pairs(states)
    if not found:
        return []
    rows = [row for builtin, cfdem in found for row in compare(study, table, builtin, cfdem)]
    with replacing(study / "engines.csv") as temporary:
        pd.DataFrame(rows).to_csv(temporary, index=False)
    (study / "figures").mkdir(exist_ok=True)
    return [study / "engines.csv", figure(study, found, study / "figures" / "engines.png")]
