"""A study spec: a base scene, fixed settings and axes to vary, from a TOML file.

    name = "seeds-and-stiffness"
    description = "..."
    reference = "FM-r6-E2.5e6-s1"          # optional: the member others are compared with
    engine = "auto"                         # optional: collapse run --engine

    [base]                                  # a preset ...
    regime = "free-fall"
    size = "M"
    resolution = 6
    # scene = "my_scene.toml"               # ... or a scene file (relative to the spec)

    [set]                                   # scene fields given to every member
    numerics.end_time = 0.06

    [axes]                                  # members = the product of these lists
    particles.youngs_modulus = [2.5e6, 5e6]
    numerics.seed = [1, 2]
    # regime / size / resolution are axes too when the base is a preset; `engine` is an axis
    # (a member's own `collapse run --engine`, e.g. ["builtin", "cfdem"] to compare the two)

    # or, instead of [axes], an explicit list:
    # [[members]]
    # particles.youngs_modulus = 2.5e6

Scene fields are written as TOML dotted keys (`section.field`, the layout of
scene.toml, cfdem_collapse/scene/definition.py); they arrive here as nested
tables and are flattened back to dotted names.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from cfdem_collapse.errors import StudyError
from cfdem_collapse.run.runner import Engine

#: Axes that choose the preset itself (J19 Table 1: regime x size) and its h_i / d_p.
PRESET_AXES = ("regime", "size", "resolution")
#: The axis that chooses how a member is run, not what is simulated: its `collapse run --engine`.
ENGINE_AXIS = "engine"
ENGINES = tuple(Engine)
_TOP_KEYS = {"name", "description", "reference", "engine", "base", "set", "axes", "members"}


@dataclass(frozen=True)
class Base:
    """What every member starts from: a preset (regime, size, resolution) or a scene file."""

    regime: str | None = None
    size: str | None = None
    resolution: int | None = None
    scene_file: Path | None = None


@dataclass(frozen=True)
class StudySpec:
    """A parsed study spec; `text` is the spec exactly as given (copied to <study>/study.toml)."""

    name: str
    text: str
    base: Base
    description: str = ""
    fixed: dict[str, Any] = field(default_factory=dict)
    axes: dict[str, list[Any]] = field(default_factory=dict)
    members: list[dict[str, Any]] = field(default_factory=list)
    reference: str | None = None
    engine: str = "auto"

    @property
    def varied(self) -> list[str]:
        """Names of the varied keys, in spec order (axes, or the keys of the explicit members)."""
        if self.axes:
            return list(self.axes)
        names: list[str] = []
        for member in self.members:
            names += [k for k in member if k not in names]
        return names


def flatten(table: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """{"particles": {"youngs_modulus": 1}} -> {"particles.youngs_modulus": 1} (lists are leaves)."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, f"{name}."))
        else:
            out[name] = value
    return out


def parse_spec(text: str, origin: Path) -> StudySpec:
    """Parse spec text; `origin` is the file it came from (scene files are relative to its folder)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise StudyError(f"{origin}: not valid TOML: {error}") from None
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise StudyError(f"{origin}: unknown key(s) {sorted(unknown)}; expected {sorted(_TOP_KEYS)}")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise StudyError(f"{origin}: name = {name!r}: give the study a name (a string)")
    base = _base(data.get("base"), origin)
    axes = flatten(data.get("axes", {}))
    for key, values in axes.items():
        if not isinstance(values, list) or not values:
            raise StudyError(f"{origin}: axes.{key} = {values!r}: must be a non-empty list of values")
        if len(set(map(repr, values))) != len(values):
            raise StudyError(f"{origin}: axes.{key} = {values!r}: values repeat")
    members = [flatten(m) for m in data.get("members", [])]
    if axes and members:
        raise StudyError(f"{origin}: give either [axes] or [[members]], not both")
    if not axes and not members:
        raise StudyError(f"{origin}: no members: give [axes] (their product) or a [[members]] list")
    engines = [*axes.get(ENGINE_AXIS, []), *(m[ENGINE_AXIS] for m in members if ENGINE_AXIS in m)]
    for engine in engines:
        if engine not in ENGINES:
            raise StudyError(f"{origin}: engine = {engine!r}: choose one of {'|'.join(ENGINES)}")
    preset_keys = {k for k in (*axes, *(k for m in members for k in m)) if k in PRESET_AXES}
    if preset_keys and base.scene_file is not None:
        raise StudyError(
            f"{origin}: axes {sorted(preset_keys)} choose a preset, but [base] is the scene file {base.scene_file}"
        )
    fixed = flatten(data.get("set", {}))
    for key in fixed:
        if key in PRESET_AXES:
            raise StudyError(f"{origin}: set.{key}: {key} belongs in [base] (or [axes])")
        if key == ENGINE_AXIS:
            raise StudyError(f"{origin}: set.engine: give the study's engine as the top-level key engine = ...")
    return StudySpec(
        name=name,
        text=text,
        base=base,
        description=str(data.get("description", "")),
        fixed=fixed,
        axes=axes,
        members=members,
        reference=data.get("reference"),
        engine=str(data.get("engine", "auto")),
    )


def _base(table: Any, origin: Path) -> Base:
    if not isinstance(table, dict):
        raise StudyError(f"{origin}: [base] missing: give regime, size (and resolution) of a preset, or scene = FILE")
    unknown = set(table) - {*PRESET_AXES, "scene"}
    if unknown:
        raise StudyError(
            f"{origin}: unknown key(s) {sorted(unknown)} in [base]; expected regime, size, resolution or scene"
        )
    if "scene" in table:
        if set(table) & set(PRESET_AXES):
            raise StudyError(f"{origin}: [base] gives both scene and preset keys; choose one")
        scene_file = (origin.parent / table["scene"]).resolve()
        if not scene_file.is_file():
            raise StudyError(f"{origin}: base.scene = {table['scene']!r}: no such file ({scene_file})")
        return Base(scene_file=scene_file)
    resolution = table.get("resolution")
    if resolution is not None and not isinstance(resolution, int):
        raise StudyError(f"{origin}: base.resolution = {resolution!r}: must be a whole number of diameters")
    return Base(regime=table.get("regime"), size=table.get("size"), resolution=resolution)


def load_spec(path: Path) -> StudySpec:
    """Read and parse a study spec file."""
    if not path.is_file():
        raise StudyError(f"{path}: no such study spec")
    return parse_spec(path.read_text(), path.resolve())


def studies_dir() -> Path:
    """The shipped specs: the wheel's cfdem_collapse/studies, or the repository's studies/ (editable install)."""
    packaged = resources.files("cfdem_collapse") / "studies"
    if packaged.is_dir():
        return Path(str(packaged))
    return Path(__file__).resolve().parents[2] / "studies"


def shipped_specs() -> dict[str, Path]:
    """Specs the project ships, by name (file stem)."""
    return {path.stem: path for path in sorted(studies_dir().glob("*.toml"))}


def find_spec(name: str) -> Path:
    """A shipped spec by name, or a path to a spec file."""
    specs = shipped_specs()
    if name in specs:
        return specs[name]
    if Path(name).is_file():
        return Path(name)
    raise StudyError(f"no study {name!r}: shipped studies are {sorted(specs)} (`collapse study list`)")
