"""Does a metric converge with resolution? An extrapolation of runout, t_95 and arrest time to h_i / d_p -> inf.

For members that differ only in their resolution r = h_i / d_p, each quantity q is fitted with

    q(r) = q_inf + c r^(-p),        p > 0,

by least squares over every member (scipy.optimize.curve_fit; the generalised Richardson extrapolation
of Roache 1998 for unequal refinement ratios, which three members determine exactly). A sequence is in
its asymptotic range only if its finest three members r1 < r2 < r3 give a ratio (q3 - q2) / (q2 - q1) that
some order p > 0 gives, i.e. between 0 and ln(r3 / r2) / ln(r2 / r1); a negative ratio (the finest steps
change sign) is oscillatory convergence (Roache 1998, ch. 5), and a zero one (the finest two equal, as a
deposit front read from binned profiles can be) a settled value: for both q_inf is the mean of the finest three
and its uncertainty their largest distance to it; otherwise no q_inf is given and the reason says why. The
fit is checked on the members themselves: fitted without the finest, it predicts the finest (`check`, the
prediction minus the value), and q_inf's uncertainty is the larger of the fit's standard
error and the change of q_inf when the finest member is left out. Where there is a q_inf,
`resolution_within` gives the coarsest member from which on all are within a tolerance of it.

In a study, the members that differ only in `resolution` form a group (in accuracy_cost_free-fall one per
Young's modulus); `analyze` writes convergence.csv (one row per group and quantity, with the studies its
members come from) and figures/convergence.png (runout against 1 / r, the fit, and q_inf with its
uncertainty at 1 / r = 0), and for a study that varies the resolution alone figures/deposits.png (its
members' final deposits on each other). A study that `continues` another (its spec's top-level key, e.g.
convergence_free-fall continues accuracy_cost_free-fall to finer resolutions) takes that study's committed
members that are its own members at their resolution (`continued_members`) into its groups.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import OptimizeWarning, curve_fit

from cfdem_collapse.errors import StudyError
from cfdem_collapse.files import replacing, save_figure
from cfdem_collapse.study.folder import PROFILES, SPEC, member_dir
from cfdem_collapse.study.members import build_member, expand
from cfdem_collapse.study.reuse import same_scene
from cfdem_collapse.study.spec import StudySpec, load_spec, studies_dir

__all__ = [
    "CONTINUED_BUT",
    "LENGTHS",
    "QUANTITIES",
    "Extrapolation",
    "analyze",
    "continued_members",
    "draw",
    "draw_deposits",
    "extrapolate",
    "groups",
    "resolution_within",
    "table",
    "with_continued",
]

#: The study.csv columns extrapolated: the final runout (x_f - l_i) / l_i, the deposit's fronts at 0.1 and 0.2 h_i
#: deep (metrics.deposit_fronts), t_95 and arrest in the regime time.
QUANTITIES = ("runout", "runout_h10", "runout_h20", "t_95", "t_arrest")
#: Fields in which a continued study's member may differ from this study's and still be its run: the number of
#: ranks decomposes the same physics (the runs differ as two packings' chaos does, not in their settings).
CONTINUED_BUT = ("numerics.n_procs",)
#: Bounds of the fitted order p: below 0.2 the "limit" lies arbitrarily far out, above 4 no DEM quantity goes.
ORDER_BOUNDS = (0.2, 4.0)


@dataclass(frozen=True)
class Extrapolation:
    """The fit of one quantity against resolution."""

    quantity: str
    resolutions: tuple[float, ...]
    values: tuple[float, ...]
    #: The extrapolated value and its uncertainty; None where the sequence is not converging.
    limit: float | None
    uncertainty: float | None
    order: float | None
    #: The finest member predicted by the fit without it, minus its value (None with fewer than 4 members).
    check: float | None
    reason: str

    @property
    def converging(self) -> bool:
        return self.limit is not None


def _model(r: np.ndarray, limit: float, c: float, p: float) -> np.ndarray:
    return limit + c * r ** (-p)


def _fit(r: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(limit, c, p) and their covariance, or None where the least squares do not settle inside the bounds."""
    p0 = 1.0
    c0 = (q[0] - q[-1]) / (r[0] ** -p0 - r[-1] ** -p0)
    bounds = ([-np.inf, -np.inf, ORDER_BOUNDS[0]], [np.inf, np.inf, ORDER_BOUNDS[1]])
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OptimizeWarning)
            params, cov = curve_fit(_model, r, q, p0=(q[-1] - c0 * r[-1] ** -p0, c0, p0), bounds=bounds)
    except (RuntimeError, ValueError):
        return None
    return params, cov


def _richardson_ratio(r: np.ndarray, q: np.ndarray) -> tuple[float, float]:
    """(q3 - q2) / (q2 - q1) of three members r1 < r2 < r3, and the bound it must stay under for some order
    p > 0: (r2^-p - r3^-p) / (r1^-p - r2^-p) falls from ln(r3 / r2) / ln(r2 / r1) (p -> 0) towards 0."""
    ratio = (q[2] - q[1]) / (q[1] - q[0]) if q[1] != q[0] else math.inf
    return float(ratio), math.log(r[2] / r[1]) / math.log(r[1] / r[0])


def extrapolate(quantity: str, resolutions: list[float], values: list[float]) -> Extrapolation:
    """The fit q(r) = q_inf + c r^-p of `values` at `resolutions` (at least three distinct)."""
    ranked = np.argsort(resolutions)
    r = np.asarray(resolutions, float)[ranked]
    q = np.asarray(values, float)[ranked]
    rs, qs = tuple(map(float, r)), tuple(map(float, q))

    def no_limit(reason: str, order: float | None = None) -> Extrapolation:
        return Extrapolation(quantity, rs, qs, limit=None, uncertainty=None, order=order, check=None, reason=reason)

    if len(np.unique(r)) < 3:
        return no_limit("fewer than three resolutions")
    ratio, bound = _richardson_ratio(r[-3:], q[-3:])
    if ratio <= 0.0:  # oscillating (Roache's oscillatory convergence) or settled (q3 = q2): the finest three's band
        finest = q[-3:]
        limit = float(finest.mean())
        kind = "oscillating" if ratio < 0.0 else "settled (the finest two equal)"
        return Extrapolation(
            quantity,
            rs,
            qs,
            limit=limit,
            uncertainty=float(np.abs(finest - limit).max()),
            order=None,
            check=None,
            reason=f"{kind}: the finest three within +-{np.ptp(finest) / 2 / abs(limit):.1%} of their mean",
        )
    if not 0.0 < ratio < bound:
        return no_limit(
            f"not in the asymptotic range: the finest three give (q3 - q2) / (q2 - q1) = {ratio:.3g}, "
            f"which no order p > 0 gives (it needs 0 < ratio < {bound:.3g})"
        )
    fitted = _fit(r, q)
    if fitted is None or not math.isfinite(fitted[1][0, 0]):
        return no_limit("the fit does not settle")
    (limit, _, p), cov = fitted
    if p <= ORDER_BOUNDS[0] * 1.001:
        return no_limit(f"the fitted order falls to its bound {ORDER_BOUNDS[0]}: no limit in reach", float(p))
    uncertainty = math.sqrt(cov[0, 0])
    check = None
    if len(r) >= 4:
        without = _fit(r[:-1], q[:-1])
        if without is not None:
            check = float(_model(r[-1:], *without[0])[0] - q[-1])
            uncertainty = max(uncertainty, abs(float(without[0][0]) - float(limit)))
    return Extrapolation(
        quantity, rs, qs, limit=float(limit), uncertainty=uncertainty, order=float(p), check=check, reason="converging"
    )


def resolution_within(fit: Extrapolation, tolerance: float) -> float | None:
    """The coarsest member's resolution from which on every finer member is within `tolerance` (a fraction)
    of the extrapolated value; None without one."""
    if fit.limit is None:
        return None
    inside = [abs(q - fit.limit) <= tolerance * abs(fit.limit) for q in fit.values]
    for k in range(len(inside)):
        if all(inside[k:]):
            return fit.resolutions[k]
    return None


def table(members: pd.DataFrame, resolution: str = "resolution") -> pd.DataFrame:
    """One row per quantity: its extrapolation, order, check, uncertainty, reason, each member's distance to it
    (``errors``, a fraction of it) and the resolutions from which the members are within 5% and 10% of it
    (members: finished rows of study.csv)."""
    rows = []
    for quantity in (q for q in QUANTITIES if q in members):  # the deposit fronts need the members' profiles
        data = members[[resolution, quantity]].dropna()
        fit = extrapolate(quantity, data[resolution].tolist(), data[quantity].tolist())
        rows.append(
            {
                "quantity": quantity,
                "resolutions": " ".join(f"{r:g}" for r in fit.resolutions),
                "values": " ".join(f"{v:.4g}" for v in fit.values),
                #: each member's distance to the extrapolated value, as a fraction of it (in the order of values)
                "errors": ""
                if fit.limit is None
                else " ".join(f"{abs(v - fit.limit) / abs(fit.limit):.3f}" for v in fit.values),
                "limit": fit.limit,
                "uncertainty": fit.uncertainty,
                "order": fit.order,
                "check": fit.check,
                "within_5pct_from": resolution_within(fit, 0.05),
                "within_10pct_from": resolution_within(fit, 0.10),
                "reason": fit.reason,
            }
        )
    return pd.DataFrame(rows)


#: The column of study.csv that follows the varied values (collect.ID_COLUMNS).
_FIRST_AFTER_VARIED = "state"


def groups(members: pd.DataFrame, resolution: str = "resolution") -> list[tuple[dict[str, object], pd.DataFrame]]:
    """The finished members that differ only in `resolution`, by the values of the other varied columns
    (study.csv's columns between id and state); groups of fewer than three resolutions are left out."""
    columns = list(members.columns)
    if resolution not in columns or _FIRST_AFTER_VARIED not in columns:
        return []
    varied = [c for c in columns[1 : columns.index(_FIRST_AFTER_VARIED)] if c != resolution]
    finished = members[members["state"] == "finished"]
    found = []
    for key, group in finished.groupby(varied, dropna=False, sort=True) if varied else [((), finished)]:
        if group[resolution].nunique() >= 3:
            values = key if isinstance(key, tuple) else (key,)
            found.append((dict(zip(varied, values, strict=True)), group))
    return found


def _label(key: dict[str, object]) -> str:
    return ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}" for k, v in key.items())


#: The lengths drawn against 1 / r (J19's front and the deposit's fronts at 0.1 and 0.2 h_i deep), and their labels.
LENGTHS = {"runout": "front (J19)", "runout_h10": "0.1 $h_i$ deep", "runout_h20": "0.2 $h_i$ deep"}


def draw(found: list[tuple[dict[str, object], pd.DataFrame]], path: Path, resolution: str = "resolution") -> Path:
    """Each length of `LENGTHS` the members have against 1 / r per group, the fit q_inf + c r^-p where it
    converges, q_inf +- its uncertainty at 1 / r = 0."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4), constrained_layout=True)
    for key, group in found:
        for quantity, name in LENGTHS.items():
            if quantity not in group or group[quantity].isna().all():
                continue
            data = group[[resolution, quantity]].dropna().sort_values(resolution)
            fit = extrapolate(quantity, data[resolution].tolist(), data[quantity].tolist())
            label = f"{name}, {_label(key)}" if key else name
            (line,) = ax.plot(1.0 / data[resolution], data[quantity], "o-", label=label)
            if fit.limit is None:
                continue
            how = "oscillating"
            if fit.order is not None:
                r = np.geomspace(min(fit.resolutions), 1e4, 200)
                c = (fit.values[-1] - fit.limit) * fit.resolutions[-1] ** fit.order
                ax.plot(1.0 / r, fit.limit + c * r ** (-fit.order), ":", color=line.get_color())
                how = f"order {fit.order:.2g}"
            limit = f"limit {fit.limit:.3g} +- {fit.uncertainty:.2g} ({how})"
            ax.errorbar([0.0], [fit.limit], yerr=[fit.uncertainty or 0.0], fmt="s", color=line.get_color(), label=limit)
    ax.set_xlabel("$d_p / h_i$")
    ax.set_ylabel("final runout $(x - l_i) / l_i$")
    ax.set_xlim(left=0.0)
    ax.legend(frameon=False, fontsize=7)
    save_figure(fig, path)
    plt.close(fig)
    return path


def continued_members(spec: StudySpec) -> pd.DataFrame:
    """The finished members of the committed study `spec.continues` (studies/results/<name>: study.toml and
    study.csv) that are members of `spec` at their own values of its axes: the same scene but for the name and
    `CONTINUED_BUT`, run by the engine `spec` names (any, for ``auto``). Their study.csv rows, with a ``source``
    column naming that study; empty without one."""
    if spec.continues is None:
        return pd.DataFrame()
    folder = studies_dir() / "results" / spec.continues
    if not (folder / "study.csv").is_file() or not (folder / SPEC).is_file():
        raise StudyError(f"continues = {spec.continues!r}: {folder} holds no committed study.csv and {SPEC}")
    rows = pd.read_csv(folder / "study.csv")
    done = rows["state"] == "finished"
    if spec.engine != "auto" and "engine" in rows:  # the same runs: made by the engine this study asks for
        done &= rows["engine"] == spec.engine
    finished = set(rows.loc[done, "id"])
    continued = []
    for member in expand(load_spec(folder / SPEC)):
        values = {axis: member.values[axis] for axis in spec.varied if axis in member.values}
        if member.id not in finished or member.scene is None or len(values) < len(spec.varied):
            continue
        mine = build_member(spec, values).scene
        if mine is not None and same_scene(mine, member.scene, but=CONTINUED_BUT):
            continued.append(member.id)
    return rows[rows["id"].isin(continued)].assign(source=spec.continues)


def with_continued(spec: StudySpec, members: pd.DataFrame) -> pd.DataFrame:
    """The study's own study.csv rows and those it continues (`continued_members`), each with its ``source``."""
    own = members.assign(source=spec.name)
    continued = continued_members(spec)
    if continued.empty:
        return own
    return pd.concat([own, continued.reindex(columns=own.columns)], ignore_index=True)


def _sources(group: pd.DataFrame) -> str:
    return " ".join(sorted(set(group["source"])))


def analyze(study: Path, members: pd.DataFrame) -> list[Path]:
    """convergence.csv and figures/convergence.png, when the study (with the members it continues) varies the
    resolution; nothing otherwise."""
    found = groups(with_continued(load_spec(study / SPEC), members))
    if not found:
        return []
    rows = []
    for key, group in found:
        quantities = table(group)
        rows.append(pd.DataFrame([key] * len(quantities)).join(quantities).assign(sources=_sources(group)))
    with replacing(study / "convergence.csv") as temporary:
        pd.concat(rows, ignore_index=True).to_csv(temporary, index=False)
    (study / "figures").mkdir(exist_ok=True)
    written = [study / "convergence.csv", draw(found, study / "figures" / "convergence.png")]
    if len(found) == 1:  # a study that varies the resolution alone: its deposits on each other
        written += draw_deposits(study, found[0][1], study / "figures" / "deposits.png")
    return written


def draw_deposits(study: Path, group: pd.DataFrame, path: Path) -> list[Path]:
    """The final deposit of each of the study's own members, h / h_i against (x - l_i) / l_i
    (post/profiles.csv), with the depths of metrics.DEPOSIT_DEPTHS: where the deposits of the resolutions part.
    Nothing when no member has its profiles here."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cfdem_collapse.study.metrics import DEPOSIT_DEPTHS

    spec = load_spec(study / SPEC)
    own = group[group["source"] == spec.name].sort_values("resolution")
    drawn = 0
    fig, ax = plt.subplots(figsize=(6.5, 3.2), constrained_layout=True)
    for _, row in own.iterrows():
        profiles = member_dir(study, str(row["id"])) / PROFILES
        scene = build_member(spec, {"resolution": int(row["resolution"])}).scene
        if not profiles.is_file() or scene is None:
            continue
        table = pd.read_csv(profiles)
        last = table[table["t"] == table["t"].max()]
        ax.step((last["x"] - scene.l_i) / scene.l_i, last["h"] / scene.h_i, where="post",
                label=f"$h_i$ = {row['resolution']:g} $d_p$")  # fmt: skip
        drawn += 1
    if not drawn:
        plt.close(fig)
        return []
    for depth in DEPOSIT_DEPTHS:
        ax.axhline(depth, color="0.6", lw=0.6, ls=":")
    ax.set_xlabel("$(x - l_i) / l_i$")
    ax.set_ylabel("$h / h_i$ at the end")
    ax.set_xlim(left=0.0)
    ax.set_ylim(0.0, 0.6)
    ax.legend(frameon=False, fontsize=7)
    save_figure(fig, path)
    plt.close(fig)
    return [path]
