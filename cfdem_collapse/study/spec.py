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

import difflib
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from cfdem_collapse.errors import SceneError, StudyError
from cfdem_collapse.run.engines import Engine
from cfdem_collapse.scene import presets, rondon
from cfdem_collapse.scene.definition import Scene, accepts, field_types, type_name

__all__ = [
    "Base",
    "ENGINES",
    "ENGINE_AXIS",
    "EXPERIMENTS",
    "EXPERIMENT_AXES",
    "Experiment",
    "PRESET_AXES",
    "StudySpec",
    "find_spec",
    "flatten",
    "load_spec",
    "parse_spec",
    "shipped_specs",
    "studies_dir",
]


@dataclass(frozen=True)
class Experiment:
    """An experiment a base can be (`[base] experiment = NAME`): the function making a run's scene from its
    resolution and its choices, and the words each choice takes (the first the default)."""

    scene: Callable[..., Scene]
    choices: dict[str, tuple[str, ...]]


EXPERIMENTS = {
    "rondon2011": Experiment(rondon.scene, {"packing": tuple(rondon.Packing), "viscosity": tuple(rondon.Viscosity)}),
}
#: The axes that choose an experiment's run (keys of some experiment's choices).
EXPERIMENT_AXES = ("packing", "viscosity")
#: Axes that choose the preset itself (J19 Table 1: regime x size) and its h_i / d_p, or an experiment's run.
PRESET_AXES = ("regime", "size", "resolution", *EXPERIMENT_AXES)
#: The axis that chooses how a member is run, not what is simulated: its `collapse run --engine`.
ENGINE_AXIS = "engine"
ENGINES = tuple(Engine)
_TOP_KEYS = {"name", "description", "reference", "engine", "continues", "base", "set", "axes", "members"}


@dataclass(frozen=True)
class Base:
    """What every member starts from: a preset (regime, size, resolution), an experiment's run (experiment,
    resolution and its choices, e.g. packing) or a scene file."""

    regime: str | None = None
    size: str | None = None
    resolution: int | None = None
    scene_file: Path | None = None
    experiment: str | None = None
    chosen: dict[str, str] = field(default_factory=dict)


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
    #: A shipped study whose committed members this one continues: those with this study's scene at their
    #: own values of its axes join its convergence analysis (`convergence.continued_members`).
    continues: str | None = None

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
    """Parse and check spec text; `origin` is the file it came from (scene files are relative to its folder).

    The whole spec is checked before anything is run or written: every problem (an unknown key, with the
    nearest valid name; a value of the wrong type; an empty or repeating axis; a base that is neither a
    preset nor a scene file) is one line of the StudyError. Values in range are the members' business: a
    member whose scene is invalid is reported and the others run (members.build_member).
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise StudyError(f"{origin}: not valid TOML: {error}") from None
    problems: list[str] = []
    unknown = set(data) - _TOP_KEYS
    if unknown:
        problems.append(f"unknown key(s) {sorted(unknown)}; expected {sorted(_TOP_KEYS)}")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        problems.append(f"name = {name!r}: give the study a name (a string)")
    base = _base(data.get("base"), origin, problems)
    axes = flatten(_table(data, "axes", problems))
    for key, values in axes.items():
        if not isinstance(values, list) or not values:
            problems.append(f"axes.{key} = {values!r}: must be a non-empty list of values")
        elif len(set(map(repr, values))) != len(values):
            problems.append(f"axes.{key} = {values!r}: values repeat")
    listed = data.get("members", [])
    if not isinstance(listed, list) or not all(isinstance(m, dict) for m in listed):
        problems.append("members: write each member as a [[members]] table")
        listed = []
    members = [flatten(m) for m in listed]
    if axes and members:
        problems.append("give either [axes] or [[members]], not both")
    if not axes and not members:
        problems.append("no members: give [axes] (their product) or a [[members]] list")
    fixed = flatten(_table(data, "set", problems))
    for key in fixed:
        if key in PRESET_AXES:
            problems.append(f"set.{key}: {key} belongs in [base] (or [axes])")
        elif key == ENGINE_AXIS:
            problems.append("set.engine: give the study's engine as the top-level key engine = ...")
    values = [(f"set.{k}", k, v) for k, v in fixed.items() if k not in (*PRESET_AXES, ENGINE_AXIS)]
    for key, listed_values in axes.items():
        if isinstance(listed_values, list):
            values += [(f"axes.{key}[{i}]", key, v) for i, v in enumerate(listed_values)]
    values += [(f"members[{i}].{k}", k, v) for i, m in enumerate(members) for k, v in m.items()]
    problems += _value_problems(values, base)
    engine = data.get("engine", "auto")
    if engine not in ENGINES:
        problems.append(f"engine = {engine!r}: choose one of {'|'.join(ENGINES)}")
    reference = data.get("reference")
    if reference is not None and not isinstance(reference, str):
        problems.append(f"reference = {reference!r}: give a member's id (a string)")
    continues = data.get("continues")
    if continues is not None and (not isinstance(continues, str) or continues not in shipped_specs()):
        problems.append(f"continues = {continues!r}: name a shipped study, one of {sorted(shipped_specs())}")
    if problems:
        raise StudyError("\n".join(f"{origin}: {line}" for line in problems))
    return StudySpec(
        name=str(name),
        text=text,
        base=base,
        description=str(data.get("description", "")),
        fixed=fixed,
        axes=axes,
        members=members,
        reference=reference,
        engine=str(engine),
        continues=continues,
    )


def _table(data: dict[str, Any], key: str, problems: list[str]) -> dict[str, Any]:
    table = data.get(key, {})
    if isinstance(table, dict):
        return table
    problems.append(f"{key} = {table!r}: expected a table [{key}]")
    return {}


def _value_problems(values: list[tuple[str, str, Any]], base: Base) -> list[str]:
    """(where, dotted key, value) triples whose key is no scene field or axis, or whose value has the wrong type."""
    types = field_types()
    valid = [*PRESET_AXES, ENGINE_AXIS, *types]
    problems = []
    for where, key, value in values:
        if key in types:
            if not accepts(types[key], value):
                problems.append(f"{where} = {value!r}: expected {type_name(types[key])}, got {type(value).__name__}")
        elif key == ENGINE_AXIS:
            if value not in ENGINES:
                problems.append(f"{where} = {value!r}: choose one of {'|'.join(ENGINES)}")
        elif key in PRESET_AXES:
            if base.scene_file is not None:
                problems.append(f"{where}: {key} chooses a preset, but [base] is the scene file {base.scene_file}")
            elif (key in EXPERIMENT_AXES) != (base.experiment is not None) and key != "resolution":
                kind = "an experiment's run" if key in EXPERIMENT_AXES else "a preset"
                problems.append(f"{where}: {key} chooses {kind}, which [base] is not")
            else:
                problems += _preset_problems(where, key, value, base.experiment)
        else:
            near = difflib.get_close_matches(key, valid, n=1)
            hint = f"; did you mean {near[0]!r}?" if near else " (write section.field, e.g. particles.youngs_modulus)"
            problems.append(f"{where}: {key!r} is not a scene field{hint}")
    return problems


def _preset_problems(where: str, key: str, value: Any, experiment: str | None = None) -> list[str]:
    """A preset key's value: a known regime or size, a resolution of at least MIN_RESOLUTION diameters, one of
    the experiment's choices (its packings, its viscosity rules)."""
    if key in EXPERIMENT_AXES:
        if experiment not in EXPERIMENTS:
            return [f"{where}: {key} chooses an experiment's run, which [base] is not"]
        choices = EXPERIMENTS[experiment].choices.get(key, ())
        if not choices:
            return [f"{where}: {experiment} has no choice {key!r}"]
        return [] if value in choices else [f"{where} = {value!r}: choose one of {'|'.join(choices)}"]
    if key == "resolution":
        if isinstance(value, bool) or not isinstance(value, int) or value < presets.MIN_RESOLUTION:
            return [f"{where} = {value!r}: must be a whole number of diameters >= {presets.MIN_RESOLUTION}"]
        return []
    parse = presets.parse_regime if key == "regime" else presets.parse_size
    try:
        parse(str(value))
    except SceneError as error:
        return [f"{where}: {error}"]
    return []


def _base(table: Any, origin: Path, problems: list[str]) -> Base:
    if not isinstance(table, dict):
        problems.append("[base] missing: give regime, size (and resolution) of a preset, or scene = FILE")
        return Base()
    unknown = set(table) - {*PRESET_AXES, "scene", "experiment"}
    if unknown:
        problems.append(
            f"unknown key(s) {sorted(unknown)} in [base]; expected regime, size, resolution, experiment, packing or "
            "scene"
        )
    if "experiment" in table:
        name = table["experiment"]
        if name not in EXPERIMENTS:
            problems.append(f"base.experiment = {name!r}: choose one of {'|'.join(EXPERIMENTS)}")
            return Base()
        if set(table) & {"regime", "size", "scene"}:
            problems.append("[base] gives an experiment and a preset or scene; choose one")
        for key in ("resolution", *EXPERIMENT_AXES):
            if key in table:
                problems += _preset_problems(f"base.{key}", key, table[key], name)
        resolution = table.get("resolution")
        return Base(
            experiment=name,
            resolution=resolution if isinstance(resolution, int) else None,
            chosen={k: str(table[k]) for k in EXPERIMENT_AXES if k in table},
        )
    if "scene" in table:
        if set(table) & set(PRESET_AXES):
            problems.append("[base] gives both scene and preset keys; choose one")
        scene_file = (origin.parent / str(table["scene"])).resolve()
        if not scene_file.is_file():
            problems.append(f"base.scene = {table['scene']!r}: no such file ({scene_file})")
        return Base(scene_file=scene_file)
    for key in PRESET_AXES:
        if key in table:
            problems += _preset_problems(f"base.{key}", key, table[key])
    resolution = table.get("resolution")
    return Base(
        regime=table.get("regime"),
        size=table.get("size"),
        resolution=resolution if isinstance(resolution, int) else None,
    )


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
