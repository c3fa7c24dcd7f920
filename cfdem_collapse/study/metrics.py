"""Per-member metrics from post/series.csv and post/profiles.csv, in J19's dimensionless form (Figs. 7-8).

All times are in units of the member's regime time scale t_regime (t_F, t_I or
t_V, J19 eqs. 10-12); lengths as J19 Fig. 7: runout (x_f - l_i)/l_i and top
(y_t - h_i)/h_i; energies over E_0 (eq. 26).

J19's front x_f is the furthest grain of the deposit still in touch with it (analysis/series.py): the tip of a
layer one grain thick, a length fixed in grains. Beside it, `deposit_fronts` gives where the final deposit
is still DEPOSIT_DEPTHS x h_i thick, lengths fixed in the column's size: a resolution study tells the two
apart (a tail of one grain whose length grows with h_i / d_p moves the first and not the others).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from cfdem_collapse.analysis.series import normalized
from cfdem_collapse.scene.definition import Scene

__all__ = [
    "DEPOSIT_DEPTHS",
    "ARREST_ENERGY_FRACTION",
    "ARREST_RUNOUT_TOLERANCE",
    "TRAVEL_FRACTION",
    "arrest_time",
    "deposit_fronts",
    "difference_to_reference",
    "member_metrics",
    "travel_time",
]

#: The front has arrested once it stays within this fraction of l_i of its final position. J19 (section 4.3)
#: reads the arrest off Fig. 7's front curves ("duration ... to arrest ~3.5" t_F dry, ~2.5 t_I inertial);
#: 1% of l_i is below one step of the measured front (series.PROFILE_DX = d_p/2, 1.7% of l_i = 30 d_p), so
#: the arrest time is the time of the front's last step.
ARREST_RUNOUT_TOLERANCE = 0.01
#: ... and the collapse is over at the last frame when the grains' kinetic energy E_kx^p + E_ky^p has decayed
#: below this fraction of its peak (J19 Fig. 8: two decades below the peak by t/t_F = 4); otherwise the run
#: ended before the collapse did and the arrest time is not known (NaN).
ARREST_ENERGY_FRACTION = 0.05
#: A companion of the arrest time that one late grain cannot move: the time at which the front has covered this
#: fraction of its final travel (x_f - l_i) (the issue's first IM measurements used it: 95% of the runout).
TRAVEL_FRACTION = 0.95


#: Depths of the final deposit, as fractions of h_i, whose furthest position `deposit_fronts` reports (the
#: columns runout_h10 and runout_h20 of study.csv): 0.1 h_i is one grain at h_i = 10 d_p, 0.2 h_i two.
DEPOSIT_DEPTHS = (0.1, 0.2)


def deposit_fronts(profiles: pd.DataFrame, scene: Scene) -> dict[str, float]:
    """(x_d - l_i) / l_i for each depth of DEPOSIT_DEPTHS: x_d is the far edge of the furthest profile column of
    the last frame (post/profiles.csv: t, x = the column's near edge, h, in m) at least that deep."""
    last = profiles[profiles["t"] == profiles["t"].max()]
    width = float(np.diff(np.unique(last["x"]))[0]) if len(last) > 1 else 0.0
    l_i, h_i = scene.l_i, scene.h_i
    out = {}
    for depth in DEPOSIT_DEPTHS:
        deep = last.loc[last["h"] >= depth * h_i - 1e-12, "x"]
        far = float(deep.max()) + width if len(deep) else math.nan
        out[f"runout_h{round(100 * depth)}"] = (far - l_i) / l_i
    return out


def arrest_time(t: np.ndarray, runout: np.ndarray, energy: np.ndarray) -> float:
    """First normalised time after which |runout(t) - runout(end)| <= ARREST_RUNOUT_TOLERANCE for good.

    NaN when the grains still move at the last frame (energy[-1] > ARREST_ENERGY_FRACTION x its peak).
    """
    if energy[-1] > ARREST_ENERGY_FRACTION * energy.max():
        return math.nan
    moving = np.flatnonzero(np.abs(runout - runout[-1]) > ARREST_RUNOUT_TOLERANCE)
    return float(t[moving[-1] + 1]) if moving.size else float(t[0])


def travel_time(t: np.ndarray, runout: np.ndarray, fraction: float = TRAVEL_FRACTION) -> float:
    """First normalised time at which runout(t) >= fraction x runout(end) (NaN if the front never moved)."""
    if runout[-1] <= 0:
        return math.nan
    return float(t[np.flatnonzero(runout >= fraction * runout[-1])[0]])


def _peak(t: pd.Series, values: pd.Series) -> tuple[float, float]:
    i = int(np.argmax(values.to_numpy()))
    return float(values.iloc[i]), float(t.iloc[i])


def member_metrics(series: pd.DataFrame, scene: Scene) -> dict[str, float]:
    """Final runout and top, arrest time and t_95 (travel_time), peaks of E_kx^p/E_0 and E_ky^p/E_0 (and the
    fluid's) with their times."""
    norm = normalized(series, scene)
    energy = (norm["Ekx_p"] + norm["Eky_p"]).to_numpy()
    out = {
        "runout": float(norm["x_f"].iloc[-1]),
        "top": float(norm["y_t"].iloc[-1]),
        "t_end": float(norm["t"].iloc[-1]),
        "t_arrest": arrest_time(norm["t"].to_numpy(), norm["x_f"].to_numpy(), energy),
        "t_95": travel_time(norm["t"].to_numpy(), norm["x_f"].to_numpy()),
    }
    peaks = {"Ekx_p": norm["Ekx_p"], "Eky_p": norm["Eky_p"]}
    for column in ("Ekx_f", "Eky_f"):  # where the case has CFD output (fluid_energy.merge_fluid_energies)
        if column in series:
            peaks[column] = series[column] / series["E0"]
    for name, values in peaks.items():
        out[f"peak_{name}"], out[f"t_peak_{name}"] = _peak(norm["t"], values)
    return out


def difference_to_reference(
    series: pd.DataFrame, scene: Scene, ref: pd.DataFrame, ref_scene: Scene
) -> dict[str, float]:
    """max over normalised time of |q(t) - q_ref(t)| for q = runout and top, on the common time range.

    The reference's curve is interpolated linearly at the member's frame times (members may have other
    frame spacings or time scales); frames outside the reference's time range are left out.
    """
    a, b = normalized(series, scene), normalized(ref, ref_scene)
    inside = (a["t"] >= b["t"].iloc[0]) & (a["t"] <= b["t"].iloc[-1])
    out = {}
    for column, name in (("x_f", "runout"), ("y_t", "top")):
        diff = np.abs(a.loc[inside, column].to_numpy() - np.interp(a.loc[inside, "t"], b["t"], b[column]))
        out[f"max_diff_{name}"] = float(diff.max()) if diff.size else math.nan
    return out
