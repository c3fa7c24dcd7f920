"""`collapse run --regime R --size S --fidelity 5pct`: the cheapest settings the committed studies found.

Where a committed convergence study of the regime (a study that varies the resolution alone, with its
convergence.csv: studies/results/convergence_*) extrapolates the runout to h_i / d_p -> inf
(study/convergence.py), the choice is its coarsest member from which on every finer member is within the
tolerance of the extrapolated value of each of CONVERGED_QUANTITIES that converges (J19's front, the deposit
0.2 h_i deep, t_95, arrest): "within 5%" is then within 5% of the converged answers, at that study's Young's
modulus; a quantity with no limit (the dry front, which grows with h_i / d_p) is named, not waited for.
Otherwise a committed accuracy-cost study (studies/results/accuracy_cost_<regime>/: its
study.toml and study.csv, shipped in the wheel) gives each member's error against its reference (J19's setting
where affordable: not in the viscous regime, whose study says why) and its CPU time (study/accuracy.py), and
the cheapest member within the tolerance is chosen. Either member's varied settings are carried to the
requested size: they are
dimensionless (h_i / d_p, cells in d_p, DEM steps per CFD step, domain in d_p), except the Young's modulus,
which is carried as its ratio to the preset's (the presets keep E / (rho_p g d_p) of J19 across sizes,
scaling.similar_youngs_modulus), so the setting keeps its meaning for L, M and S alike (J19 section 2.3).
The study's [set] fields are its conditions, not settings, and are not carried.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from cfdem_collapse.errors import SceneError, StudyError
from cfdem_collapse.scene import presets
from cfdem_collapse.scene.definition import Scene
from cfdem_collapse.scene.presets import Size
from cfdem_collapse.scene.scaling import Regime, similar_youngs_modulus
from cfdem_collapse.study import convergence
from cfdem_collapse.study.accuracy import cheapest_within
from cfdem_collapse.study.folder import SPEC
from cfdem_collapse.study.members import apply_overrides, build_member, expand
from cfdem_collapse.study.spec import PRESET_AXES, load_spec, studies_dir

__all__ = [
    "CONVERGED_QUANTITIES",
    "E_FIELD",
    "Fidelity",
    "choose",
    "choose_converged",
    "choose_for",
    "fidelity_scene",
    "ladders",
    "parse_level",
    "results_for",
]

_LEVEL = re.compile(r"^(\d+(?:\.\d+)?)pct$")
E_FIELD = "particles.youngs_modulus"


def parse_level(text: str) -> float:
    """'5pct' -> 0.05 (the error allowed, as a fraction of the reference's runout)."""
    match = _LEVEL.match(text)
    if not match or not 0 < float(match.group(1)) < 100:
        raise SceneError(f"--fidelity = {text!r}: write the error allowed as <N>pct, 0 < N < 100 (e.g. 5pct)")
    return float(match.group(1)) / 100


def results_for(regime: Regime) -> Path:
    """The committed accuracy-cost study of a regime."""
    return studies_dir() / "results" / f"accuracy_cost_{regime.value}"


@dataclass(frozen=True)
class Fidelity:
    """The member a study chose, where it comes from, and its settings."""

    study: Path
    member: str
    reference: str
    error: float
    cost_fraction: float
    resolution: int
    youngs_factor: float  # the member's E over its preset's
    fields: dict[str, Any]  # other varied scene fields (dimensionless)
    #: chosen against the extrapolated runout of a convergence study (`reference` then says which), not a member
    converged: bool = False

    def describe(self) -> str:
        settings = [f"h_i/d_p = {self.resolution}", f"E x {self.youngs_factor:.3g}"]
        settings += [f"{k} = {v}" for k, v in self.fields.items()]
        source = f"--fidelity: {', '.join(settings)} from member {self.member} of {self.study / 'study.csv'}"
        if self.converged:
            return (
                f"{source} (at most {self.error:.1%} from {self.reference}; every finer member within the "
                f"tolerance; CPU time {self.cost_fraction:.1%} of the study's finest member's)"
            )
        if self.member == self.reference:
            return f"{source} (the study's reference: none of its cheaper members is within the tolerance)"
        return (
            f"{source} (error {self.error:.1%} of the runout of its reference {self.reference}, CPU time "
            f"{self.cost_fraction:.1%} of the reference's)"
        )


def _youngs_factor(scene: Scene) -> float:
    """The scene's E over its preset's (the presets keep E / (rho_p g d_p) of J19: presets.preset)."""
    return scene.particles.youngs_modulus / similar_youngs_modulus(presets.E_REF, presets.D_REF, scene.d_p)


def choose(study: Path, tolerance: float) -> Fidelity:
    """The cheapest member of the study folder `study` (study.toml + study.csv) within `tolerance`."""
    table_path, spec_path = study / "study.csv", study / "study.toml"
    if not table_path.is_file() or not spec_path.is_file():
        raise StudyError(f"{study}: no committed accuracy-cost study (study.toml and study.csv) to choose from")
    spec = load_spec(spec_path)
    best = cheapest_within(pd.read_csv(table_path), tolerance, spec.reference)
    member = next(m for m in expand(spec) if m.id == best["id"])
    assert member.scene is not None
    resolution = int(member.values.get("resolution", spec.base.resolution or presets.DEFAULT_RESOLUTION))
    fields = {k: v for k, v in member.values.items() if k not in (*PRESET_AXES, E_FIELD)}
    return Fidelity(
        study=study,
        member=member.id,
        reference=str(best["reference"]),
        error=float(best["error"]),
        cost_fraction=float(best["cost_fraction"]),
        resolution=resolution,
        youngs_factor=_youngs_factor(member.scene),
        fields=fields,
    )


def ladders(regime: Regime) -> list[Path]:
    """The committed convergence studies of `regime`: folders of studies/results with a convergence.csv whose
    spec varies the resolution alone, on a preset of this regime."""
    found = []
    for folder in sorted((studies_dir() / "results").iterdir()):
        if (folder / SPEC).is_file() and (folder / "convergence.csv").is_file():
            spec = load_spec(folder / SPEC)
            if spec.varied == ["resolution"] and spec.base.regime == regime.value:
                found.append(folder)
    return found


#: What a converged setting must get within the tolerance of its extrapolated value, where it has one: J19's
#: front, the deposit 0.2 h_i deep (metrics.deposit_fronts), t_95 and the arrest time.
CONVERGED_QUANTITIES = ("runout", "runout_h20", "t_95", "t_arrest")


def choose_converged(study: Path, tolerance: float) -> Fidelity | None:
    """The coarsest member of the convergence study `study` from which on every finer one is within `tolerance`
    of the extrapolated value of each of CONVERGED_QUANTITIES that has one (its own members and those it
    continues, `convergence.continued_members`); None where none has one, or no member is that close."""
    spec = load_spec(study / SPEC)
    found = convergence.groups(convergence.with_continued(spec, pd.read_csv(study / "study.csv")))
    if len(found) != 1:
        return None  # a convergence study holds everything but the resolution: one group
    group = found[0][1].sort_values("resolution")
    fits, needs = {}, []
    for quantity in (q for q in CONVERGED_QUANTITIES if q in group and group[q].notna().sum() >= 3):
        data = group[["resolution", quantity]].dropna()
        fit = convergence.extrapolate(quantity, data["resolution"].tolist(), data[quantity].tolist())
        if fit.limit is not None:
            fits[quantity] = fit
            needs.append(convergence.resolution_within(fit, tolerance))
    if not fits or any(need is None for need in needs):
        return None
    resolution = max(need for need in needs if need is not None)
    row = group[group["resolution"] == resolution].iloc[0]
    scene = build_member(spec, {"resolution": int(resolution)}).scene
    assert scene is not None
    limits = {q: float(fit.limit) for q, fit in fits.items() if fit.limit is not None}
    errors = {q: abs(float(row[q]) - limit) / abs(limit) for q, limit in limits.items()}
    against = ", ".join(f"{q} {fit.limit:.4g} +- {fit.uncertainty:.2g}" for q, fit in fits.items())
    missing = [q for q in CONVERGED_QUANTITIES if q not in fits]
    return Fidelity(
        study=study,
        member=str(row["id"]),
        reference=f"the extrapolated {against}" + (f"; no limit of {', '.join(missing)}" if missing else ""),
        error=max(errors.values()),
        cost_fraction=float(row["cpu_time"]) / float(group["cpu_time"].iloc[-1]),
        resolution=int(resolution),
        youngs_factor=_youngs_factor(scene),
        fields={},
        converged=True,
    )


def choose_for(regime: Regime, tolerance: float) -> Fidelity:
    """--fidelity's choice: from the first of the regime's convergence studies (`ladders`) that extrapolates the
    runout and has a member within `tolerance` of it, else from its accuracy-cost study (`choose`)."""
    for study in ladders(regime):
        choice = choose_converged(study, tolerance)
        if choice is not None:
            return choice
    return choose(results_for(regime), tolerance)


def fidelity_scene(regime: Regime, size: Size, choice: Fidelity) -> Scene:
    """The preset (regime, size) at the chosen settings."""
    scene = presets.preset(regime, size, choice.resolution)
    youngs = {E_FIELD: scene.particles.youngs_modulus * choice.youngs_factor}
    return apply_overrides(scene, {**youngs, **choice.fields})
