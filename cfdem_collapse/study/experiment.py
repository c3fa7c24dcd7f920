"""A study's runs of Rondon et al. (2011) against the experiment's curves: experiment.csv and
figures/experiment.png.

The members are the scenes of `scene.rondon` (named rondon2011-<packing>-r<N>, -mu_lab appended for the
experiment's viscosity); the experiment's curves are the digitised ones in studies/data/rondon2011 (their README
says where they come from). Times compare in units of t_V, or in seconds for the experiment's viscosity
(`rondon.lab_time`), the front as Delta L / L_i = (x_f - L_i) / L_i, the base's excess pore pressure p_e in Pa
(`analysis.pore_pressure`; the column and the densities are the experiment's). Per member: the final runout and
the time to 95% of it, each against the experiment's, and the extreme of p_e over the window the data covers
(from 1.1 s on), which is positive under a loose column and negative under a dense one in the experiment; and the
deposit: the surface profile h(x) at the experiment's last profile time within the member's span, against the
experiment's (its height at DEPOSIT_AT from the back wall in the table, both profiles in the figure).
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
    "COMPARED_AT", "DATA", "DEPOSIT_AT", "RUN_NAME", "TRAVEL", "analyze", "compare", "experiment_curves",
    "experiment_profiles", "run_of", "simulated_curves", "simulated_profile",
]  # fmt: skip

#: The experiment's curves (studies/data/rondon2011).
DATA = "data/rondon2011"
#: Scene names of the experiment's runs (a study member's name goes on with the labels of its own values).
RUN_NAME = re.compile(r"^rondon2011-(dense|loose)-r(\d+)(-mu_lab)?(?:-.+)?$")
#: The fraction of the final runout whose time is compared (t_95).
TRAVEL = 0.95
#: The first time of the experiment's pressure series [s]: extremes are compared from there on.
PRESSURE_FROM = 1.1
#: The experiment's times [s] at which front and pressure are compared (linear interpolation in both series).
COMPARED_AT = (2.0, 5.0, 10.0)
#: Where the deposits' heights are compared: this far from the back wall [m].
DEPOSIT_AT = 0.01
_PROFILE_FILE = re.compile(r"^profile_(dense|loose)_t([0-9.]+)s\.csv$")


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


def experiment_profiles(packing: rondon.Packing) -> dict[float, pd.DataFrame]:
    """The experiment's surface profiles of `packing` by their time [s]: columns x_m, h_m (studies/data)."""
    out = {}
    for path in sorted((studies_dir() / DATA / "profiles").glob("profile_*.csv")):
        match = _PROFILE_FILE.match(path.name)
        if match and match.group(1) == packing.value:
            out[float(match.group(2))] = pd.read_csv(path, comment="#")[["x_m", "h_m"]]
    return out


def simulated_profile(study: Path, state: MemberState, t_lab: float) -> tuple[float, pd.DataFrame]:
    """A member's surface profile (post/profiles.csv: x_m, h_m above the base) at the frame nearest the
    experiment's time `t_lab` [s], and that frame's time in the experiment's seconds."""
    scene = state.member.scene
    assert scene is not None
    packing, _, viscosity = run_of(state)
    profiles = pd.read_csv(member_dir(study, state.member.id) / "post" / "profiles.csv")
    times = np.unique(profiles["t"].to_numpy())
    lab = np.array([rondon.lab_time(t, scene, packing, viscosity) for t in times])
    nearest = times[int(np.argmin(np.abs(lab - t_lab)))]
    frame = profiles[profiles["t"] == nearest]
    return float(lab[times == nearest][0]), pd.DataFrame({"x_m": frame["x"].to_numpy(), "h_m": frame["h"].to_numpy()})


def _last_profile_time(profiles: dict[float, pd.DataFrame], span: float) -> float | None:
    """The experiment's last profile time within a member's `span` [s] (None: none)."""
    within = [t for t in profiles if t <= span * (1 + 1e-6)]
    return max(within) if within else None


def _deposit(study: Path, state: MemberState, packing: rondon.Packing, span: float) -> dict[str, float]:
    """The deposits compared at the experiment's last profile time within the member's `span` [s]."""
    profiles = experiment_profiles(packing)
    t = _last_profile_time(profiles, span)
    if t is None:
        return {"profile_t_s": np.nan, "h_deposit_m": np.nan, "h_deposit_experiment_m": np.nan}
    _, sim = simulated_profile(study, state, t)
    experiment = profiles[t]
    return {
        "profile_t_s": t,
        "h_deposit_m": float(np.interp(DEPOSIT_AT, sim["x_m"], sim["h_m"])),
        "h_deposit_experiment_m": float(np.interp(DEPOSIT_AT, experiment["x_m"], experiment["h_m"])),
    }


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
        **_deposit(study, state, packing, float(sim["t_s"].iloc[-1])),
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
    """Front, base pressure (against the experiment's time) and deposit profiles, dense and loose side by side."""
    fig, axes = plt.subplots(3, 2, figsize=(9, 8.5), constrained_layout=True)
    for col, packing in enumerate(rondon.Packing):
        front, pressure = experiment_curves(packing)
        profiles = experiment_profiles(packing)
        top, bottom, deposit = axes[0, col], axes[1, col], axes[2, col]
        bottom.sharex(top)
        top.plot(front["t_s"], front["delta_L_over_L_i"], "ko", ms=4, label="experiment")
        bottom.plot(pressure["t_s"], pressure["p_excess_Pa"], "ko", ms=4, label="experiment")
        mine = sorted((s for s in runs if f"-{packing.value}-" in s.member.id), key=lambda s: s.member.id)
        drawn: set[float] = set()
        for shade, state in zip(np.linspace(0.6, 0.0, max(len(mine), 1)), mine, strict=False):
            sim = simulated_curves(study, state)
            label = state.member.id.removeprefix("rondon2011-")
            style = "--" if run_of(state)[2] is rondon.Viscosity.EXPERIMENT else "-"
            top.plot(sim["t_s"], sim["delta_L_over_L_i"], style, color=str(shade), label=label)
            bottom.plot(sim["t_s"], sim["p_excess_Pa"], style, color=str(shade), label=label)
            t = _last_profile_time(profiles, float(sim["t_s"].iloc[-1]))
            if t is not None:
                t_sim, surface = simulated_profile(study, state, t)
                deposit.plot(100 * surface["x_m"], 100 * surface["h_m"], style, color=str(shade),
                             label=f"{label} at {t_sim:.3g} s")  # fmt: skip
                if t not in drawn:
                    marker = "o" if not drawn else "s"
                    deposit.plot(100 * profiles[t]["x_m"], 100 * profiles[t]["h_m"], "k" + marker, ms=3,
                                 mfc="none" if drawn else "k", label=f"experiment at {t:g} s")  # fmt: skip
                    drawn.add(t)
        height = rondon.HEIGHT[packing] * 100
        top.set_title(f"{packing.value}: phi = {rondon.SOLID_FRACTION[packing]}, H = {height:g} cm", fontsize=9)
        top.set_ylabel(r"$\Delta L / L_i$")
        bottom.set_ylabel("$p_e$ at the base (Pa)")
        bottom.axhline(0.0, color="0.7", lw=0.6)
        bottom.set_xlabel("t (s, the experiment's: equal t / t_V; mu_lab: equal t)")
        deposit.set_xlabel("x from the back wall (cm)")
        deposit.set_ylabel("surface h (cm)")
        for ax in (top, deposit):
            if ax.get_legend_handles_labels()[0]:  # a packing with no member and no profile in its span has none
                ax.legend(frameon=False, fontsize=7)
    save_figure(fig, path)
    plt.close(fig)
    return path
