"""Study figures: every member's front and top curves (J19 Fig. 7 style), and what accuracy costs."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from cfdem_collapse.analysis import phase_diagram  # noqa: E402
from cfdem_collapse.analysis.series import normalized  # noqa: E402
from cfdem_collapse.files import save_figure
from cfdem_collapse.study.accuracy import FIDELITY_TOLERANCE  # noqa: E402
from cfdem_collapse.study.collect import read_series  # noqa: E402
from cfdem_collapse.study.folder import MemberState, State  # noqa: E402

__all__ = ["accuracy_cost", "cost", "curves", "draw"]


def curves(study: Path, states: list[MemberState], reference: str | None, path: Path) -> Path:
    """(x_f - l_i)/l_i and (y_t - h_i)/h_i against t/t_regime for every finished member; the reference in black."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.6), constrained_layout=True)
    for s in states:
        if s.state is not State.FINISHED or s.member.scene is None:
            continue
        norm = normalized(read_series(study, s.member), s.member.scene)
        style = {"color": "k", "lw": 2.0, "zorder": 3} if s.member.id == reference else {"lw": 1.0}
        a.plot(norm["t"], norm["x_f"], label=s.member.id, **style)
        b.plot(norm["t"], norm["y_t"], **style)
    a.set_xlabel("$t/t_{regime}$")
    a.set_ylabel("$(x_f - l_i)/l_i$")
    b.set_xlabel("$t/t_{regime}$")
    b.set_ylabel("$(y_t - h_i)/h_i$")
    a.legend(fontsize=6, frameon=False)
    fig.suptitle(f"members (reference {reference}, thick)", fontsize=9)
    save_figure(fig, path)
    plt.close(fig)
    return path


def cost(table: pd.DataFrame, path: Path) -> Path:
    """Release wall time against grains (log-log, fitted exponent b of wall ~ N^b), and error against cost."""
    done = table[table["state"] == State.FINISHED.value]
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.4), constrained_layout=True)
    wall = done["wall_time"].to_numpy(float)
    grains = done["grains"].to_numpy(float)
    a.loglog(grains, wall, "ko")
    if len(np.unique(grains)) >= 2:
        slope = np.polyfit(np.log(grains), np.log(wall), 1)[0]
        a.set_title(f"wall time ~ grains^{slope:.2f}", fontsize=9)
    a.set_xlabel("grains")
    a.set_ylabel("run wall time (s)")
    if "max_diff_runout" in done:
        b.plot(wall, done["max_diff_runout"], "ko", label="runout")
        b.plot(wall, done["max_diff_top"], "s", color="0.5", label="top")
        b.legend(frameon=False)
    b.set_xlabel("run wall time (s)")
    b.set_ylabel("max |difference to reference|")
    save_figure(fig, path)
    plt.close(fig)
    return path


def accuracy_cost(table: pd.DataFrame, tolerance: float, path: Path) -> Path:
    """Error against the reference (accuracy.py) over CPU time as a fraction of the reference's; Pareto front
    joined, the tolerance drawn, every member labelled (errors below 0.01%, the reference's own, at 0.01%)."""
    done = table[table["state"] == State.FINISHED.value].sort_values("cost_fraction")
    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    ax.loglog(done["cost_fraction"], 100 * done["error"].clip(lower=1e-4), "o", color="0.6", label="member")
    front = done[done["pareto"].astype(bool)]
    ax.loglog(front["cost_fraction"], 100 * front["error"].clip(lower=1e-4), "k-o", label="Pareto front")
    for _, row in done.iterrows():
        ax.annotate(row["id"], (row["cost_fraction"], 100 * max(row["error"], 1e-4)), fontsize=6,
                    xytext=(3, 3), textcoords="offset points")  # fmt: skip
    ax.axhline(100 * tolerance, color="tab:red", lw=0.8, ls="--", label=f"{tolerance:.0%}")
    ax.set_xlabel("CPU time / reference's")
    ax.set_ylabel("error in runout (% of the reference's)")
    ax.legend(frameon=False, fontsize=8)
    save_figure(fig, path)
    plt.close(fig)
    return path


def draw(study: Path, states: list[MemberState], reference: str | None, table: pd.DataFrame) -> list[Path]:
    """figures/curves.png, cost.png and, with a reference, accuracy_cost.png and phase_diagram.png."""
    out = study / "figures"
    out.mkdir(exist_ok=True)
    paths = [curves(study, states, reference, out / "curves.png"), cost(table, out / "cost.png")]
    if "error" in table:
        paths.append(accuracy_cost(table, FIDELITY_TOLERANCE, out / "accuracy_cost.png"))
    scenes = [s.member.scene for s in states if s.member.scene is not None]
    paths.append(phase_diagram.draw(out / "phase_diagram.png", scenes, replace=True))  # J19 Fig. 1, members marked
    return paths
