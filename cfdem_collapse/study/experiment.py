"""A study's runs of Rondon et al. (2011) against the experiment's curves: experiment.csv and
figures/experiment.png.

The members are the scenes of `scene.rondon` (named rondon2011-<packing>-r<N>, -mu_lab appended for the
experiment's viscosity); the experiment's curves are the digitised ones in studies/data/rondon2011 (their README
says where they come from). Times compare in units of t_V, or in seconds for the experiment's viscosity
(`rondon.lab_time`), the front as Delta L / L_i = (x_f - L_i) / L_i, the base's excess pore pressure p_e in Pa
(`analysis.pore_pressure`; the column and the densities are the experiment's). Per member: the final runout and
the time to 95% of it, each against the experiment's, and the extreme of p_e over the window the data covers
(from 1.1 s on), which is positive under a loose column and negative under a dense one in the experiment.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from cfdem_collapse.files import replacing, save_figure  # noqa: E402
from cfdem_collapse.output.packing_log import packed_column  # noqa: E402
from cfdem_collapse.scene import rondon  # noqa: E402
from cfdem_collapse.study.collect import read_series  # noqa: E402
from cfdem_collapse.study.folder import MemberState, State, member_dir  # noqa: E402
from cfdem_collapse.study.spec import studies_dir  # noqa: E402

__all__ = [
    "COMPARED_AT", "DATA", "RUN_NAME", "TRAVEL", "analyze", "compare", "experiment_curves", "run_of",
    "simulated_curves",
]  # fmt: skip

#: The experiment's curves (studies/data/rondon2011).
DATA = "data/rondon2011"
#: Scene names of the experiment's runs.
RUN_NAME = re.compile(r"^rondon2011-(dense|loose)-r(\d+)(-mu_lab)?$")
#: The fraction of the final runout whose time is compared (t_95).
TRAVEL = 0.95
#: The first time of the experiment's pressure series [s]: extremes are compared from there on.
PRESSURE_FROM = 1.1
#: The experiment's times [s] at which front and pressure are compared (linear interpolation in both series).
COMPARED_AT = (2.0, 5.0, 10.0)


def experiment_curves(packing: rondon.Packing) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The experiment's (front, pressure) of `packing`: columns t_s, delta_L_over_L_i and t_s, p_excess_Pa."""
    folder = studies_dir() / DATA
    front = pd.read_csv(folder / f"front_{packing.value}.csv", comment="#")
    pressure = pd.read_csv(folder / f"pore_pressure_{packing.value}.csv", comment="#")
    return front[["t_s", "delta_L_over_L_i"]], pressure[["t_s", "p_excess_Pa"]]


def run_of(state: MemberState) -> tuple[rondon.Packing, int, rondon.Viscosity]:
    """The packing, resolution and viscosity rule of a member, from its scene's name (RUN_NAME)."""
    match = RUN_NAME.match(state.member.scene.name if state.member.scene else "")
    if match is None:
        raise ValueError(f"{state.member.id}: not a run of rondon2011 (its scene is not named like {RUN_NAME.pattern})")
    viscosity = rondon.Viscosity.EXPERIMENT if match.group(3) else rondon.Viscosity.SIMILAR
    return rondon.Packing(match.group(1)), int(match.group(2)), viscosity


def simulated_curves(study: Path, state: MemberState) -> pd.DataFrame:
    """A member's t_s (the experiment's seconds), delta_L_over_L_i and p_excess_Pa."""
    scene = state.member.scene
    assert scene is not None
    packing, _, viscosity = run_of(state)
    series = read_series(study, state.member)
    return pd.DataFrame(
        {
            "t_s": [rondon.lab_time(t, scene, packing, viscosity) for t in series["t"]],
            "delta_L_over_L_i": (series["x_f"] - scene.l_i) / scene.l_i,
            "p_excess_Pa": series["p_e"] if "p_e" in series else np.nan,
        }
    )


def _travel_time(t: pd.Series, runout: pd.Series) -> float:
    """The first time the runout reaches TRAVEL of its final value."""
    reached = runout.to_numpy() >= TRAVEL * float(runout.iloc[-1])
    return float(t.to_numpy()[np.argmax(reached)])


def _extreme(t: pd.Series, p: pd.Series, packing: rondon.Packing) -> float:
    """The experiment's sign of extreme from PRESSURE_FROM on: the minimum under a dense column, the maximum under
    a loose one."""
    window = p[t >= PRESSURE_FROM]
    return float(window.min() if packing is rondon.Packing.DENSE else window.max())


def compare(study: Path, state: MemberState) -> dict[str, Any]:
    """One member's row of experiment.csv."""
    packing, resolution, viscosity = run_of(state)
    sim = simulated_curves(study, state)
    front, pressure = experiment_curves(packing)
    column = packed_column(member_dir(study, state.member.id))
    runout_sim, runout_exp = float(sim["delta_L_over_L_i"].iloc[-1]), float(front["delta_L_over_L_i"].iloc[-1])
    return {
        "id": state.member.id,
        "packing": packing.value,
        "resolution": resolution,
        "viscosity": viscosity.value,
        "phi": column.phi if column else np.nan,
        "phi_experiment": rondon.SOLID_FRACTION[packing],
        "runout": runout_sim,
        "runout_experiment": runout_exp,
        "runout_error": runout_sim / runout_exp - 1.0,
        "t_95_s": _travel_time(sim["t_s"], sim["delta_L_over_L_i"]),
        "t_95_experiment_s": _travel_time(front["t_s"], front["delta_L_over_L_i"]),
        "p_e_extreme_Pa": _extreme(sim["t_s"], sim["p_excess_Pa"], packing),
        "p_e_extreme_experiment_Pa": _extreme(pressure["t_s"], pressure["p_excess_Pa"], packing),
        "simulated_s": float(sim["t_s"].iloc[-1]),
        **_at_times(sim, front, pressure),
    }


def _at_times(sim: pd.DataFrame, front: pd.DataFrame, pressure: pd.DataFrame) -> dict[str, float]:
    """Runout and p_e of the member and of the experiment at each of COMPARED_AT (NaN past the member's end)."""
    out = {}
    for t in COMPARED_AT:
        within = t <= float(sim["t_s"].iloc[-1])
        for name, ours, theirs, column in (
            ("runout", sim, front, "delta_L_over_L_i"),
            ("p_e", sim, pressure, "p_excess_Pa"),
        ):
            simulated = float(np.interp(t, ours["t_s"], ours[column])) if within else np.nan
            out[f"{name}_{t:g}s"] = simulated
            out[f"{name}_{t:g}s_experiment"] = float(np.interp(t, theirs["t_s"], theirs[column]))
    return out


def _runs(states: list[MemberState]) -> list[MemberState]:
    return [
        s for s in states
        if s.state is State.FINISHED and s.member.scene is not None and RUN_NAME.match(s.member.scene.name)
    ]  # fmt: skip


def analyze(study: Path, states: list[MemberState]) -> list[Path]:
    """experiment.csv and figures/experiment.png where the study has finished runs of the experiment."""
    runs = _runs(states)
    if not runs:
        return []
    with replacing(study / "experiment.csv") as temporary:
        pd.DataFrame([compare(study, s) for s in runs]).to_csv(temporary, index=False)
    (study / "figures").mkdir(exist_ok=True)
    return [study / "experiment.csv", _figure(study, runs, study / "figures" / "experiment.png")]


def _figure(study: Path, runs: list[MemberState], path: Path) -> Path:
    """Front and base pressure against the experiment's time, dense and loose side by side."""
    fig, axes = plt.subplots(2, 2, figsize=(9, 6), sharex="col", constrained_layout=True)
    for col, packing in enumerate(rondon.Packing):
        front, pressure = experiment_curves(packing)
        top, bottom = axes[0, col], axes[1, col]
        top.plot(front["t_s"], front["delta_L_over_L_i"], "ko", ms=4, label="experiment")
        bottom.plot(pressure["t_s"], pressure["p_excess_Pa"], "ko", ms=4, label="experiment")
        mine = sorted((s for s in runs if f"-{packing.value}-" in s.member.id), key=lambda s: s.member.id)
        for shade, state in zip(np.linspace(0.6, 0.0, max(len(mine), 1)), mine, strict=False):
            sim = simulated_curves(study, state)
            label = state.member.id.removeprefix("rondon2011-")
            style = "--" if run_of(state)[2] is rondon.Viscosity.EXPERIMENT else "-"
            top.plot(sim["t_s"], sim["delta_L_over_L_i"], style, color=str(shade), label=label)
            bottom.plot(sim["t_s"], sim["p_excess_Pa"], style, color=str(shade), label=label)
        height = rondon.HEIGHT[packing] * 100
        top.set_title(f"{packing.value}: phi = {rondon.SOLID_FRACTION[packing]}, H = {height:g} cm", fontsize=9)
        top.set_ylabel(r"$\Delta L / L_i$")
        bottom.set_ylabel("$p_e$ at the base (Pa)")
        bottom.axhline(0.0, color="0.7", lw=0.6)
        bottom.set_xlabel("t (s, the experiment's: equal t / t_V; mu_lab: equal t)")
        top.legend(frameon=False, fontsize=7)
    save_figure(fig, path)
    plt.close(fig)
    return path
