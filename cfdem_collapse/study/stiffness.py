"""The effect of Young's modulus (J19 Appendix D, Fig. 9): do softer grains change the collapse?

Members that differ only in particles.youngs_modulus form a group (in a stiffness study: one per regime);
the group's stiffest member is its reference. Per member, stiffness.csv gives E / E_stiff, the final
runout and top and their differences to the stiff member's, the largest differences of the runout and top
curves over normalised time (metrics.difference_to_reference), the peak E_kx^p and E_ky^p over the stiff
member's (J19: the deposit is insensitive to E over two decades, the peak energies are not: they fall as E
rises) and the CPU time over the stiff member's. figures/stiffness.png is Fig. 9: final deposits (a-c)
and grain energies (d-f) of each group, one line per E.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from cfdem_collapse.analysis.figures import TIME_LABEL  # noqa: E402
from cfdem_collapse.files import replacing, save_figure
from cfdem_collapse.study.collect import read_series  # noqa: E402
from cfdem_collapse.study.folder import MemberState  # noqa: E402
from cfdem_collapse.study.metrics import difference_to_reference  # noqa: E402
from cfdem_collapse.study.similarity import Run, finished_runs  # noqa: E402

__all__ = ["AXIS", "analyze", "draw", "groups", "table"]

AXIS = "particles.youngs_modulus"


def _group_key(values: dict[str, Any]) -> str:
    return repr(sorted((k, v) for k, v in values.items() if k != AXIS))


def groups(study: Path, states: list[MemberState]) -> list[list[tuple[MemberState, Run]]]:
    """Finished members that differ only in E, stiffest first; only groups of two or more."""
    runs = {r.id: r for r in finished_runs(study, states)}
    out: dict[str, list[tuple[MemberState, Run]]] = {}
    for s in states:
        if s.member.id in runs and AXIS in s.member.values:
            out.setdefault(_group_key(s.member.values), []).append((s, runs[s.member.id]))
    ordered = [sorted(g, key=lambda m: -m[1].scene.particles.youngs_modulus) for g in out.values()]
    return [g for g in ordered if len(g) >= 2]


def table(study: Path, states: list[MemberState], metrics: pd.DataFrame) -> pd.DataFrame:
    """stiffness.csv's rows (see the module docstring)."""
    rows = []
    by_id = metrics.set_index("id")
    for group in groups(study, states):
        stiff_state, stiff = group[0]
        ref = by_id.loc[stiff.id]
        ref_series = read_series(study, stiff_state.member)
        for state, run in group:
            m = by_id.loc[run.id]
            diff = difference_to_reference(read_series(study, state.member), run.scene, ref_series, stiff.scene)
            rows.append({
                "id": run.id, "regime": run.scene.regime.value, "youngs_modulus": run.scene.particles.youngs_modulus,
                "E_over_stiff": run.scene.particles.youngs_modulus / stiff.scene.particles.youngs_modulus,
                "stiff": stiff.id, "runout": m["runout"], "top": m["top"],
                "runout_diff": m["runout"] - ref["runout"], "top_diff": m["top"] - ref["top"],
                "max_diff_runout": diff["max_diff_runout"], "max_diff_top": diff["max_diff_top"],
                "peak_Ekx_p_over_stiff": m["peak_Ekx_p"] / ref["peak_Ekx_p"],
                "peak_Eky_p_over_stiff": m["peak_Eky_p"] / ref["peak_Eky_p"],
                "cpu_over_stiff": m["cpu_time"] / ref["cpu_time"],
            })  # fmt: skip
    return pd.DataFrame(rows)


def draw(study: Path, states: list[MemberState], path: Path) -> Path:
    """J19 Fig. 9: per group, the final flow-depth profile (top) and E_kx^p, E_ky^p over E_0 (bottom) by E."""
    found = groups(study, states)
    fig, axes = plt.subplots(2, len(found), figsize=(4.2 * len(found), 6), squeeze=False, constrained_layout=True)
    for k, group in enumerate(found):
        deposit, energy = axes[0][k], axes[1][k]
        for _, run in group:
            label = f"E = {run.scene.particles.youngs_modulus:.3g} Pa"
            final = run.profiles[run.profiles["t"] == run.profiles["t"].max()]
            (line,) = deposit.step(final["x"] / run.scene.l_i, final["h"] / run.scene.h_i, where="post", label=label)
            energy.plot(run.series["t"], run.series["Ekx_p"], color=line.get_color(), label=label)
            energy.plot(run.series["t"], run.series["Eky_p"], "--", color=line.get_color())
        scene = group[0][1].scene
        regime, extent = scene.regime, max(float(r.profiles.loc[r.profiles["h"] > 0, "x"].max()) for _, r in group)
        deposit.set_title(f"{regime.value}, $h_i$ = {scene.column.h_i:g} $d_p$: final deposit", fontsize=9)
        deposit.set_xlabel("$x/l_i$")
        deposit.set_ylabel("$h/h_i$")
        deposit.set_xlim(0, 1.1 * extent / scene.l_i)
        deposit.legend(frameon=False, fontsize=7)
        energy.set_xlabel(TIME_LABEL[regime])
        energy.set_ylabel("$E^p_{kx}/E_0$ (solid), $E^p_{ky}/E_0$ (dashed)")
    save_figure(fig, path)
    plt.close(fig)
    return path


def analyze(study: Path, states: list[MemberState], metrics: pd.DataFrame) -> list[Path]:
    """stiffness.csv and figures/stiffness.png, when the study varies E; nothing otherwise."""
    rows = table(study, states, metrics)
    if rows.empty:
        return []
    with replacing(study / "stiffness.csv") as temporary:
        rows.to_csv(temporary, index=False)
    (study / "figures").mkdir(exist_ok=True)
    return [study / "stiffness.csv", draw(study, states, study / "figures" / "stiffness.png")]
