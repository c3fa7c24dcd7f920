"""Similarity across grain sizes (J19 section 2.3, Figs. 6-8): do L, M and S fall on one curve in J19's units?

Members are grouped by regime and grain diameter d_p; the seeds of a group give its scatter. On a common
grid of normalised time t/t_regime (the range every member of the regime covers, GRID_POINTS points), for
q = runout (x_f - l_i)/l_i and top (y_t - h_i)/h_i (J19 Fig. 7):

    size spread   D_q = max_t [ max over sizes of mean_q(t) - min over sizes of mean_q(t) ]
    seed scatter  S_q = max_t [ max over seeds of q(t) - min over seeds of q(t) ], over the groups with >= 2 seeds
    score         D_q / S_q    (<= 1: the sizes differ no more than the seeds of one size do)

The figures: master curves with the seeds' range as error bars (Fig. 7), flow-depth profiles at J19's
instants overlaid by size (Fig. 6; the first seed of each size), grain energies by size (Fig. 8).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from cfdem_collapse.analysis.figures import TIME_LABEL  # noqa: E402
from cfdem_collapse.analysis.series import normalized  # noqa: E402
from cfdem_collapse.analysis.snapshots import FIG3_INSTANTS  # noqa: E402
from cfdem_collapse.files import replacing, save_figure
from cfdem_collapse.scene.definition import Scene  # noqa: E402
from cfdem_collapse.scene.scaling import Regime  # noqa: E402
from cfdem_collapse.study.collect import read_series  # noqa: E402
from cfdem_collapse.study.folder import MemberState, State, member_dir  # noqa: E402

__all__ = [
    "GRID_POINTS",
    "QUANTITIES",
    "Run",
    "analyze",
    "by_regime_and_size",
    "draw_curves",
    "draw_energies",
    "draw_profiles",
    "finished_runs",
    "scores",
    "varies_size",
]

GRID_POINTS = 200
QUANTITIES = {"x_f": "runout", "y_t": "top"}


@dataclass(frozen=True)
class Run:
    """One finished member: its scene, normalised series and flow-depth profiles (SI, post/profiles.csv)."""

    id: str
    scene: Scene
    series: pd.DataFrame
    profiles: pd.DataFrame


def finished_runs(study: Path, states: list[MemberState]) -> list[Run]:
    """The finished members with their scene, series and flow-depth profiles."""
    runs = []
    for s in states:
        if s.state is State.FINISHED and s.member.scene is not None:
            profiles = pd.read_csv(member_dir(study, s.member.id) / "post" / "profiles.csv")
            runs.append(Run(s.member.id, s.member.scene, normalized(read_series(study, s.member), s.member.scene),
                            profiles))  # fmt: skip
    return runs


def by_regime_and_size(runs: list[Run]) -> dict[Regime, dict[float, list[Run]]]:
    """{regime: {d_p: [runs (seeds)]}}, sizes largest first."""
    groups: dict[Regime, dict[float, list[Run]]] = {}
    for run in runs:
        groups.setdefault(run.scene.regime, {}).setdefault(run.scene.d_p, []).append(run)
    return {regime: dict(sorted(sizes.items(), reverse=True)) for regime, sizes in groups.items()}


def varies_size(runs: list[Run]) -> bool:
    """True when some regime holds members of two grain sizes or more (a similarity study)."""
    return any(len(sizes) >= 2 for sizes in by_regime_and_size(runs).values())


def _grid(runs: list[Run]) -> np.ndarray:
    start = max(float(r.series["t"].iloc[0]) for r in runs)
    end = min(float(r.series["t"].iloc[-1]) for r in runs)
    return np.linspace(start, end, GRID_POINTS)


def _on_grid(run: Run, column: str, t: np.ndarray) -> np.ndarray:
    return np.interp(t, run.series["t"], run.series[column])


def scores(runs: list[Run]) -> pd.DataFrame:
    """One row per regime and quantity: sizes, seeds, size spread D, seed scatter S, score D / S."""
    rows = []
    for regime, sizes in by_regime_and_size(runs).items():
        t = _grid([r for group in sizes.values() for r in group])
        for column, name in QUANTITIES.items():
            curves = {d: np.array([_on_grid(r, column, t) for r in group]) for d, group in sizes.items()}
            means = np.array([c.mean(axis=0) for c in curves.values()])
            spread = float((means.max(axis=0) - means.min(axis=0)).max())
            seeded = [c for c in curves.values() if len(c) >= 2]
            scatter = max((float((c.max(axis=0) - c.min(axis=0)).max()) for c in seeded), default=np.nan)
            rows.append({
                "regime": regime.value, "quantity": name, "sizes": len(sizes),
                "seeds": max(len(c) for c in curves.values()), "size_spread": spread, "seed_scatter": scatter,
                "score": spread / scatter if scatter > 0 else np.nan,
            })  # fmt: skip
    return pd.DataFrame(rows)


def _label(d_p: float, group: list[Run]) -> str:
    return f"d_p = {d_p * 1e3:g} mm" + (f" ({len(group)} seeds)" if len(group) > 1 else "")


def draw_curves(runs: list[Run], path: Path) -> Path:
    """J19 Fig. 7: runout and top against normalised time, mean of the seeds with their range, by size."""
    groups = by_regime_and_size(runs)
    fig, axes = plt.subplots(2, len(groups), figsize=(4.2 * len(groups), 6), squeeze=False, constrained_layout=True)
    for k, (regime, sizes) in enumerate(groups.items()):
        t = _grid([r for group in sizes.values() for r in group])
        for row, (column, name) in enumerate(QUANTITIES.items()):
            ax = axes[row][k]
            for d_p, group in sizes.items():
                curves = np.array([_on_grid(r, column, t) for r in group])
                mean = curves.mean(axis=0)
                (line,) = ax.plot(t, mean, label=_label(d_p, group))
                if len(group) > 1:
                    ax.fill_between(t, curves.min(axis=0), curves.max(axis=0), color=line.get_color(), alpha=0.25)
            ax.set_xlabel(TIME_LABEL[regime])
            ax.set_ylabel(f"{name}: " + ("$(x_f - l_i)/l_i$" if column == "x_f" else "$(y_t - h_i)/h_i$"))
            ax.set_title(regime.value, fontsize=9)
            ax.legend(frameon=False, fontsize=7)
    save_figure(fig, path)
    plt.close(fig)
    return path


def _nearest_profile(run: Run, instant: float) -> pd.DataFrame:
    times = np.sort(run.profiles["t"].unique())
    t = times[np.argmin(np.abs(times / run.scene.regime_time - instant))]
    return run.profiles[run.profiles["t"] == t]


def draw_profiles(runs: list[Run], path: Path) -> Path:
    """J19 Fig. 6: flow-depth profiles h/h_i against x/l_i at the paper's four instants, sizes overlaid."""
    groups = by_regime_and_size(runs)
    fig, axes = plt.subplots(len(groups), 4, figsize=(13, 2.4 * len(groups)), squeeze=False, constrained_layout=True)
    for k, (regime, sizes) in enumerate(groups.items()):
        for j, instant in enumerate(FIG3_INSTANTS[regime]):
            ax = axes[k][j]
            for d_p, group in sizes.items():
                run = group[0]
                p = _nearest_profile(run, instant)
                ax.step(p["x"] / run.scene.l_i, p["h"] / run.scene.h_i, where="post", lw=1.0, label=_label(d_p, [run]))
            ax.set_title(f"{regime.value}: {TIME_LABEL[regime]} = {instant:g}", fontsize=8)
            ax.set_xlabel("$x/l_i$")
            ax.set_ylabel("$h/h_i$")
            ax.set_xlim(0, None)
        axes[k][0].legend(frameon=False, fontsize=6)
    save_figure(fig, path)
    plt.close(fig)
    return path


def draw_energies(runs: list[Run], path: Path) -> Path:
    """J19 Fig. 8: E_kx^p/E_0 (solid) and E_ky^p/E_0 (dashed), mean of the seeds, by size."""
    groups = by_regime_and_size(runs)
    fig, axes = plt.subplots(1, len(groups), figsize=(4.2 * len(groups), 3.4), squeeze=False, constrained_layout=True)
    for k, (regime, sizes) in enumerate(groups.items()):
        ax = axes[0][k]
        t = _grid([r for group in sizes.values() for r in group])
        for d_p, group in sizes.items():
            ekx = np.mean([_on_grid(r, "Ekx_p", t) for r in group], axis=0)
            eky = np.mean([_on_grid(r, "Eky_p", t) for r in group], axis=0)
            (line,) = ax.plot(t, ekx, label=_label(d_p, group))
            ax.plot(t, eky, "--", color=line.get_color())
        ax.set_xlabel(TIME_LABEL[regime])
        ax.set_ylabel("$E^p_{kx}/E_0$ (solid), $E^p_{ky}/E_0$ (dashed)")
        ax.set_title(regime.value, fontsize=9)
        ax.legend(frameon=False, fontsize=7)
    save_figure(fig, path)
    plt.close(fig)
    return path


def analyze(study: Path, states: list[MemberState]) -> list[Path]:
    """similarity.csv and the three figures, when the study varies the grain size; nothing otherwise."""
    runs = finished_runs(study, states)
    if not varies_size(runs):
        return []
    with replacing(study / "similarity.csv") as temporary:
        scores(runs).to_csv(temporary, index=False)
    out = study / "figures"
    out.mkdir(exist_ok=True)
    return [
        study / "similarity.csv",
        draw_curves(runs, out / "similarity_curves.png"),
        draw_profiles(runs, out / "similarity_profiles.png"),
        draw_energies(runs, out / "similarity_energies.png"),
    ]
