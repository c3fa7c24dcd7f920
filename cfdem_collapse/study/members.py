"""The members of a study: one scene each (base + fixed settings + this member's values), with a readable id.

A member whose scene is invalid keeps its SceneError message instead of a
scene: it is reported, and the other members run.
"""

from __future__ import annotations

import dataclasses
import itertools
import re
from dataclasses import dataclass
from typing import Any

from cfdem_collapse.errors import StudyError
from cfdem_collapse.scene import presets
from cfdem_collapse.scene.definition import Fluid, Scene, SceneError
from cfdem_collapse.study.spec import ENGINE_AXIS, EXPERIMENTS, PRESET_AXES, StudySpec

__all__ = ["LABELS", "Member", "apply_overrides", "build_member", "expand", "member_id"]

#: Short labels of the usual axes in member ids (e.g. FM-r6-E2.5e6-s1); other fields use their own name.
LABELS = {
    "resolution": "r",
    "particles.youngs_modulus": "E",
    "numerics.seed": "s",
    "column.h_i": "h",
    "column.l_i": "l",
    "particles.d_p": "d",
    "particles.friction": "mu",
    "particles.friction_pour": "mupour",
    "particles.rolling_friction_pour": "murpour",
    "particles.restitution": "e",
    "fluid.mu_f": "muf",
    "fluid.rho_f": "rhof",
    "fluid.model_type": "model",
    "numerics.coupling_interval": "ci",
    "numerics.cell_size": "dx",
    "numerics.dt": "dt",
    "numerics.n_procs": "np",
}
_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]")


@dataclass(frozen=True)
class Member:
    """One case of a study: its id, the values it was given, and its scene (None when invalid)."""

    id: str
    values: dict[str, Any]
    scene: Scene | None
    error: str | None = None


def apply_overrides(scene: Scene, overrides: dict[str, Any]) -> Scene:
    """The scene with dotted fields replaced, e.g. {"particles.youngs_modulus": 5e6} (validated by Scene)."""
    sections: dict[str, dict[str, Any]] = {}
    for key, value in overrides.items():
        section, _, name = key.partition(".")
        current = getattr(scene, section, None) if section != "name" else None
        kind = Fluid if section == "fluid" else type(current)
        if not name or "." in name or not dataclasses.is_dataclass(kind):
            raise SceneError(f"{key}: not a scene field (write section.field, e.g. particles.youngs_modulus)")
        if name not in {f.name for f in dataclasses.fields(kind)}:
            raise SceneError(f"{key}: [{section}] has no field {name!r}")
        sections.setdefault(section, {})[name] = value
    changes: dict[str, Any] = {}
    for section, values in sections.items():
        current = getattr(scene, section)
        changes[section] = dataclasses.replace(current if current is not None else Fluid(), **values)
    try:
        return dataclasses.replace(scene, **changes)
    except TypeError as error:  # a value of the wrong type that the dataclass cannot hold
        raise SceneError(str(error)) from None


def _short(value: Any) -> str:
    """2500000.0 -> '2.5e6', 0.1 -> '0.1', 3 -> '3' (ids stay short and readable)."""
    if isinstance(value, float):
        text = f"{value:.4g}"
        return re.sub(r"e([+-])0*(\d)", lambda m: "e" + ("-" if m.group(1) == "-" else "") + m.group(2), text)
    return str(value)


def member_id(name: str, values: dict[str, Any], with_resolution: int | None) -> str:
    """Readable id: the scene's name, r<h_i/d_p> for presets, then label+value of each varied key."""
    parts = [name]
    if with_resolution is not None:
        parts.append(f"r{with_resolution}")
    for key, value in values.items():
        if key in PRESET_AXES:
            continue  # in the preset's name (e.g. IM) and r<N> already, or in the experiment's scene name
        if key == ENGINE_AXIS:
            parts.append(str(value))  # IM-r10-cfdem
            continue
        parts.append(f"{LABELS.get(key, key.rpartition('.')[2])}{_short(value)}")
    return _UNSAFE.sub("_", "-".join(parts))


def _base_scene(spec: StudySpec, values: dict[str, Any]) -> tuple[Scene, int | None]:
    base = spec.base
    if base.scene_file is not None:
        return Scene.load(base.scene_file), None
    if base.experiment is not None:  # its scenes' names hold the run and the resolution
        experiment = EXPERIMENTS[base.experiment]
        chosen = {key: values.get(key, base.chosen.get(key, words[0])) for key, words in experiment.choices.items()}
        return experiment.scene(
            resolution=values.get("resolution", base.resolution or presets.DEFAULT_RESOLUTION), **chosen
        ), None
    regime = values.get("regime", base.regime)
    size = values.get("size", base.size)
    resolution = values.get("resolution", base.resolution or presets.DEFAULT_RESOLUTION)
    if regime is None or size is None:
        raise SceneError("the preset needs a regime and a size: give them in [base] or as axes")
    return presets.preset(regime, size, resolution), resolution


def build_member(spec: StudySpec, values: dict[str, Any]) -> Member:
    """The member of `values`: base scene, then [set], then the member's own values (which win)."""
    preset_values = {k: v for k, v in values.items() if k in PRESET_AXES}
    fields = {k: v for k, v in values.items() if k not in (*PRESET_AXES, ENGINE_AXIS)}
    try:
        base, resolution = _base_scene(spec, preset_values)
    except SceneError as error:  # an unknown regime or size, a resolution below the minimum
        name = spec.base.scene_file.stem if spec.base.scene_file else "preset"
        return Member(member_id(name, values, None), values, None, str(error))
    ident = member_id(base.name, values, resolution)
    try:
        return Member(ident, values, apply_overrides(base, {**spec.fixed, **fields}).replace(name=ident))
    except SceneError as error:
        return Member(ident, values, None, str(error))


def expand(spec: StudySpec) -> list[Member]:
    """All members: the product of the axes (first axis slowest) or the explicit list, ids unique."""
    if spec.axes:
        keys = list(spec.axes)
        combos = [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*spec.axes.values())]
    else:
        combos = spec.members
    members = [build_member(spec, values) for values in combos]
    seen: dict[str, dict[str, Any]] = {}
    for member in members:
        if member.id in seen:
            raise StudyError(f"members {seen[member.id]} and {member.values} get the same id {member.id!r}")
        seen[member.id] = member.values
    if spec.reference is not None and spec.reference not in seen:
        raise StudyError(f"reference = {spec.reference!r}: no such member; members are {sorted(seen)}")
    return members
