"""A scene: everything that defines one column-collapse simulation, in SI units.

Geometry is given in multiples of the mean particle diameter d_p, as in J19
section 3.1 (l_i = h_i = 30 d_p, L = 150 d_p, H = 80 d_p, W = 10 d_p). A scene
is validated on construction; an invalid one raises SceneError naming the
field, the value and the limit (or the expected type). Scenes round-trip
through TOML; a file that is not valid TOML raises SceneError with the line
and column, a missing one MissingFileError.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field
from enum import Enum, StrEnum
from pathlib import Path
from typing import Any

import tomli_w

from cfdem_collapse.errors import MissingFileError, SceneError, toml_syntax_error
from cfdem_collapse.scene import scaling
from cfdem_collapse.scene.packing import PHI_RANGE
from cfdem_collapse.scene.scaling import Regime

__all__ = [
    "Column", "ContinuityForm", "Domain", "Fluid", "ModelType", "Numerics", "Particles", "Scene", "SceneError",
    "described",
]  # fmt: skip


def described(default: Any, *, unit: str, meaning: str, limits: str = "", source: str = "", invalid: Any = None) -> Any:
    """A scene field with its entry in the scene-field reference (`cfdem_collapse.scene.reference`): its unit
    (``d_p`` for multiples of the mean diameter, ``-`` for none), meaning, limits as `validate` enforces them,
    source, and a value `validate` refuses (the reference's test sets it and expects a SceneError naming the
    field)."""
    return field(
        default=default,
        metadata={"unit": unit, "meaning": meaning, "limits": limits, "source": source, "invalid": invalid},
    )


@dataclass(frozen=True)
class Column:
    """Initial column behind the gate, in particle diameters (J19 Fig. 2b)."""

    l_i: float = described(
        30.0,
        unit="d_p",
        meaning="length of the column behind the gate (along x)",
        limits="> 0, < domain.L",
        source="J19 sec. 3.1, Fig. 2b",
        invalid=0.0,
    )
    h_i: float = described(
        30.0,
        unit="d_p",
        meaning="height of the column over the base",
        limits="> 0, <= (domain.H - particles.d_b) / 2 (the pour fills 2 h_i over the base)",
        source="J19 sec. 3.1, Fig. 2b",
        invalid=0.0,
    )
    solid_fraction: float | None = described(
        None,
        unit="-",
        meaning="bulk solid fraction phi of the packed column (none: what the pour gives, 0.56-0.59 by "
        "resolution); the packing protocol searches the pour's friction and rolling resistance for it and the "
        "release restores the grains' friction. Excludes particles.friction_pour and rolling_friction_pour",
        limits=f"[{PHI_RANGE[0]}, {PHI_RANGE[1]}], the protocol's calibrated range",
        source="scene/packing.py; Rondon et al. 2011 (dense 0.60, loose 0.55)",
        invalid=0.7,
    )
    solid_fraction_tolerance: float = described(
        0.005,
        unit="-",
        meaning="how far the packed column's phi may lie from column.solid_fraction",
        limits="(0, 0.05]",
        source="scene/packing.py",
        invalid=0.1,
    )
    gate_speed: float | None = described(
        None,
        unit="sqrt(g h_i)",
        meaning="speed at which the gate (a plate at x = l_i over the column's height) is lifted along +y at the "
        "release, until its lower edge has cleared the column; none: the gate is removed at once (J19). A dry "
        "scene's only: the fluid of a coupled run has no moving wall",
        limits="> 0; a scene without fluid",
        source="J19 sec. 3.1 (the column released at once); a laboratory gate rises at a finite speed",
        invalid=0.0,
    )

    @property
    def aspect_ratio(self) -> float:
        """a = h_i / l_i."""
        return self.h_i / self.l_i


@dataclass(frozen=True)
class Domain:
    """Box L x H x W in particle diameters; periodic in the width z (J19 section 3.1)."""

    L: float = described(
        150.0,
        unit="d_p",
        meaning="box length along the flow x (walls at x = 0 and L)",
        limits="> column.l_i; a whole multiple of numerics.cell_size",
        source="J19 sec. 3.1",
        invalid=0.0,
    )
    H: float = described(
        80.0,
        unit="d_p",
        meaning="box height along y (gravity along -y; a wall on top)",
        limits=">= 2 column.h_i; a whole multiple of numerics.cell_size",
        source="J19 sec. 3.1",
        invalid=0.0,
    )
    W: float = described(
        10.0,
        unit="d_p",
        meaning="periodic width along z",
        limits=">= 3 (1 + 2 sigma_d); a whole number; a whole multiple of numerics.cell_size",
        source="J19 sec. 3.1",
        invalid=2.0,
    )


@dataclass(frozen=True)
class Particles:
    """Grains and their Hertz contact parameters (J19 section 3.1, Table 1)."""

    d_p: float = described(
        1e-3, unit="m", meaning="mean grain diameter", limits="> 0", source="J19 Table 1", invalid=0.0
    )
    sigma_d: float = described(
        0.1,
        unit="-",
        meaning="standard deviation of the Gaussian grain size over d_p; sampled at d_p (1 + k sigma_d), "
        "k = -2..2, weighted by the normal density",
        limits="[0, 0.4)",
        source="J19 sec. 3.1",
        invalid=0.4,
    )
    rho_p: float = described(
        2650.0, unit="kg/m^3", meaning="grain density", limits="> 0, > fluid.rho_f", source="J19 Table 1", invalid=0.0
    )
    youngs_modulus: float = described(
        2.5e8,
        unit="Pa",
        meaning="Young's modulus of the Hertz contact (the DEM step scales as E^-1/2)",
        limits="> 0",
        source="J19 Table 1; E ~ d_p, eq. 23",
        invalid=0.0,
    )
    poisson_ratio: float = described(
        0.24,
        unit="-",
        meaning="Poisson's ratio of the Hertz contact",
        limits="(0, 0.5)",
        source="J19 Table 1",
        invalid=0.5,
    )
    friction: float = described(
        0.5,
        unit="-",
        meaning="Coulomb friction of grain-grain and grain-wall contacts in the release",
        limits="> 0",
        source="J19 Table 1",
        invalid=0.0,
    )
    restitution: float = described(
        0.5, unit="-", meaning="coefficient of restitution", limits="(0, 1]", source="J19 Table 1", invalid=1.5
    )
    #: The walls get a material type of their own (LIGGGHTS type 3) when this is set.
    wall_friction: float | None = described(
        None,
        unit="-",
        meaning="Coulomb friction of grain-wall contacts (the box's planes) in the release (none: `friction`)",
        limits="> 0",
        source="J19 Table 1 gives one friction for both",
        invalid=0.0,
    )
    d_b: float = described(
        1.0,
        unit="d_p",
        meaning="diameter of the immobile base grains (one layer, triangular close packing)",
        limits="> 0",
        source="J19 sec. 3.1 (a rough base)",
        invalid=0.0,
    )
    #: More friction packs the column looser (J19's columns average a solid fraction of 0.56, section 5).
    friction_pour: float | None = described(
        None,
        unit="-",
        meaning="friction while the column is poured and settles (none: `friction`); the release uses "
        "`friction`. More friction packs the column looser",
        limits="> 0",
        source="the packing protocol (case/render.py)",
        invalid=0.0,
    )
    #: LIGGGHTS `rolling_friction cdt`: the torque coefficientRollingFriction x |F_n| x R against the rolling.
    rolling_friction_pour: float | None = described(
        None,
        unit="-",
        meaning="rolling resistance while the column is poured and settles (none: none); with friction_pour "
        "1.0, 0.1 packs the h_i = 30 d_p column at J19's 0.56 where the plain pour reaches 0.58-0.59. The "
        "release has none",
        limits="> 0",
        source="LIGGGHTS rolling_friction cdt",
        invalid=0.0,
    )


class ContinuityForm(StrEnum):
    """The forms of d(alpha_f)/dt in the continuity equation (`Fluid.ddt_voidfraction`), in the words of
    CFDEMcoupling's useDDTvoidfraction (cfdemCloud.C)."""

    A = "a"
    B = "b"
    OFF = "off"


class ModelType(StrEnum):
    """The coupling model sets of cfdemSolverPiso (`Fluid.model_type`, couplingProperties' modelType)."""

    A = "A"
    B = "B"


#: The Fluid fields that take one of a set of words: their choices, and CFDEMcoupling's name for them.
_CHOICES = {"ddt_voidfraction": (ContinuityForm, "useDDTvoidfraction"), "model_type": (ModelType, "modelType")}


@dataclass(frozen=True)
class Fluid:
    """Ambient Newtonian fluid, and the form of its continuity equation."""

    rho_f: float = described(
        1000.0,
        unit="kg/m^3",
        meaning="fluid density",
        limits="> 0, < particles.rho_p",
        source="J19 Table 1",
        invalid=0.0,
    )
    mu_f: float = described(
        1e-3,
        unit="Pa s",
        meaning="dynamic viscosity",
        limits="> 0",
        source="J19 Table 1; scaled as d_p^1.5 between sizes, eq. 16",
        invalid=0.0,
    )
    #: d(alpha_f)/dt in the continuity equation, the words of CFDEMcoupling's ``useDDTvoidfraction``
    #: (cfdemCloud.C). ``off`` (cfdemSolverPiso's default, what a CFDEM user like J19 runs unless they
    #: set it): div(alpha_f u_f) = 0. J19 eq. (C.1b) writes d(alpha_f)/dt + div(alpha_f u_f) = 0:
    #: ``a`` takes d(alpha_f)/dt = div(alpha_s U_s), the divergence of the grains' volume flux (explicit
    #: in it: the fast-response hard case, tau_p = T_c / 10, diverges); ``b`` the voidfraction's change
    #: over the CFD step, which jumps by V_p / 29 / V_c whenever a marker point of the divided model
    #: crosses a cell face, and the jumps become pressure pulses that feed the fluid (the hard cases VL
    #: and dense gain more kinetic energy than E_0). IM at h_i = 10 d_p, E x0.01: peak E_kx^p / E_0 0.0104
    #: (off), 0.0091 (a), 0.0168 (b, with E_k^f above E_k^p from the start).
    ddt_voidfraction: ContinuityForm = described(
        ContinuityForm.OFF,
        unit="-",
        meaning="d(alpha_f)/dt in the continuity equation: off (div(alpha_f u_f) = 0), a (the divergence of "
        "the grains' volume flux) or b (the voidfraction's change over the CFD step)",
        limits="one of a, b, off",
        source="CFDEMcoupling cfdemCloud.C useDDTvoidfraction; J19 eq. C.1b",
        invalid="c",
    )
    #: couplingProperties' modelType (Zhou et al. 2010's sets I and II, as cfdemSolverPiso.C solves them).
    #: ``A`` (J19 eqs. C.1a, C.2a): the fluid has -alpha_f grad p, the grains get V_i (-grad p + div T)
    #: and the Di Felice drag with alpha_f^(2 - chi). ``B``: the fluid has -grad p, the grains get no
    #: pressure-gradient or viscous force and the drag with alpha_f^(1 - chi), DiFeliceDrag.C's drag for
    #: B, which is the exponent J19 eq. C.10 writes. Both keep Archimedes' buoyancy.
    model_type: ModelType = described(
        ModelType.A,
        unit="-",
        meaning="CFDEMcoupling's coupling model set: A (fluid -alpha_f grad p; grains get pressure-gradient, "
        "viscous and Di Felice drag with alpha_f^(2 - chi)) or B (fluid -grad p; drag with alpha_f^(1 - chi) only)",
        limits="one of A, B",
        source="couplingProperties modelType (cfdemSolverPiso.C); J19 eqs. C.1a, C.2a, C.10",
        invalid="C",
    )
    #: CFDEMcoupling's Archimedes force model, -rho_f V_i g on each grain. cfdemSolverPiso has no gravity in
    #: the fluid, so its p has no hydrostatic part and gradPForce carries no buoyancy: without this model
    #: the grains sink with their full weight m_i g. ``false`` is not physical; it is the force set that
    #: reproduces J19's inertial numbers (IM at h_i = 30 d_p, E x0.01: IM/FM peak E_kx^p 0.48 and arrest
    #: at 2.45 t_I without, 0.30 and 2.78 t_I with; J19: about one half and ~2.5 t_I; docs/accuracy.md).
    archimedes: bool = described(
        True,
        unit="-",
        meaning="Archimedes' buoyancy -rho_f V_i g on each grain (the fluid has no gravity, so the pressure "
        "gives none); false is the force set that reproduces J19's inertial numbers",
        limits="true or false",
        source="CFDEMcoupling Archimedes.C; J19 App. C",
        invalid="yes",
    )

    def __post_init__(self) -> None:
        """The words of TOML (or of a caller) as their enums; SceneError for a word that is not one."""
        for name, (kind, cfdem_name) in _CHOICES.items():
            value = getattr(self, name)
            try:
                object.__setattr__(self, name, kind(value))
            except ValueError:
                limit = f"must be one of {', '.join(kind)} (CFDEMcoupling's {cfdem_name})"
                field_name = f"fluid.{name}"
                raise SceneError(
                    f"{field_name} = {value!r}: {limit}", field=field_name, value=value, limit=limit
                ) from None


@dataclass(frozen=True)
class Numerics:
    """Discretisation and output. None means "derive the stable / regime default"."""

    dt: float | None = described(
        None,
        unit="s",
        meaning="DEM time step (none: 0.7 x the limit min(0.2 T_Rayleigh, 0.2 t_Hertz) at the smallest grain "
        "and the impact speed sqrt(2 g h_i): J19's 1e-6 s for d_p = 1 mm)",
        limits="> 0, <= the stability limit",
        source="scene/scaling.py dem_step_limit; J19 sec. 3.1",
        invalid=1.0,
    )
    cell_size: float = described(
        2.0,
        unit="d_p",
        meaning="CFD cell edge",
        limits="> 0; domain.L, H, W whole multiples of it",
        source="J19 sec. 3.1",
        invalid=0.0,
    )
    coupling_interval: int = described(
        10,
        unit="DEM steps",
        meaning="DEM steps per CFD step",
        limits=">= 1",
        source="J19 sec. 3.1 (1e-5 s / 1e-6 s)",
        invalid=0,
    )
    end_time: float | None = described(
        None,
        unit="s",
        meaning="simulated time (none: 6 t_F, 4 t_I or 1 t_V by regime)",
        limits="> 0",
        source="J19 Fig. 8, eqs. 10-12",
        invalid=0.0,
    )
    n_frames: int = described(
        60, unit="-", meaning="output frames (LIGGGHTS dumps and CFD write times)", limits=">= 2", invalid=1
    )
    seed: int = described(
        5489, unit="-", meaning="random seed of the pour (LIGGGHTS insertion and size classes)", limits="> 0", invalid=0
    )
    n_procs: int = described(
        1, unit="-", meaning="MPI ranks (LIGGGHTS' decomposition; the coupled run's ranks)", limits=">= 1", invalid=0
    )


#: Default end time in units of the regime's macroscopic time scale: J19 Fig. 8
#: shows the particle energy dissipated by t/t_F = 5 (free-fall), t/t_I = 2.5
#: (inertial, the fluid energy decays later) and t/t_V = 1 (viscous).
END_TIME_IN_REGIME_TIME = {Regime.FREE_FALL: 6.0, Regime.INERTIAL: 4.0, Regime.VISCOUS: 1.0}


@dataclass(frozen=True)
class Scene:
    """One immersed (or dry) granular column collapse."""

    name: str = described("custom", unit="-", meaning="the scene's name (case and member names)")
    column: Column = field(default_factory=Column)
    domain: Domain = field(default_factory=Domain)
    particles: Particles = field(default_factory=Particles)
    fluid: Fluid | None = field(default_factory=Fluid)
    numerics: Numerics = field(default_factory=Numerics)

    def __post_init__(self) -> None:
        validate(self)

    # --- dimensional geometry (m) ---
    @property
    def d_p(self) -> float:
        return self.particles.d_p

    @property
    def l_i(self) -> float:
        return self.column.l_i * self.d_p

    @property
    def h_i(self) -> float:
        return self.column.h_i * self.d_p

    @property
    def size(self) -> tuple[float, float, float]:
        """Domain (L, H, W) in metres."""
        return (self.domain.L * self.d_p, self.domain.H * self.d_p, self.domain.W * self.d_p)

    # --- particle size distribution ---
    @property
    def diameter_classes(self) -> list[tuple[float, float]]:
        """Discrete Gaussian of diameters: (diameter, number fraction) pairs.

        LIGGGHTS' particletemplate/sphere has one radius each, so the Gaussian
        (mean d_p, std sigma_d d_p, J19 section 3.1) is sampled at
        d_p (1 + k sigma_d), k = -2..2, weighted by the normal density.
        """
        p = self.particles
        if p.sigma_d == 0.0:
            return [(p.d_p, 1.0)]
        ks = range(-2, 3)
        weights = [math.exp(-0.5 * k * k) for k in ks]
        total = sum(weights)
        return [(p.d_p * (1.0 + k * p.sigma_d), w / total) for k, w in zip(ks, weights, strict=True)]

    @property
    def r_min(self) -> float:
        return min(d for d, _ in self.diameter_classes) / 2.0

    # --- scaling ---
    @property
    def step_limit(self) -> scaling.StepLimit:
        p = self.particles
        return scaling.dem_step_limit(
            self.r_min, p.rho_p, youngs_modulus=p.youngs_modulus, poisson_ratio=p.poisson_ratio, h_i=self.h_i
        )

    @property
    def dt(self) -> float:
        """DEM time step: the scene's, or the stable default."""
        return self.numerics.dt if self.numerics.dt is not None else self.step_limit.default

    @property
    def regime(self) -> Regime:
        """Flow regime in the Courrech du Pont phase diagram; dry scenes are free-fall."""
        if self.fluid is None:
            return Regime.FREE_FALL
        f, p = self.fluid, self.particles
        st = scaling.stokes_number(p.d_p, p.rho_p, f.rho_f, f.mu_f)
        return scaling.classify(st, scaling.density_ratio(p.rho_p, f.rho_f))

    @property
    def regime_time(self) -> float:
        """Macroscopic time scale of the scene's regime (J19 eqs. 10-12)."""
        p = self.particles
        rho_f = self.fluid.rho_f if self.fluid else 0.0
        regime = self.regime
        if regime is Regime.FREE_FALL:
            return scaling.t_free_fall(self.h_i, p.rho_p, rho_f)
        assert self.fluid is not None
        if regime is Regime.VISCOUS:
            return scaling.t_viscous(self.h_i, p.d_p, p.rho_p, self.fluid.mu_f)
        return scaling.t_inertial(self.h_i, p.d_p, p.rho_p, rho_f)

    @property
    def end_time(self) -> float:
        if self.numerics.end_time is not None:
            return self.numerics.end_time
        return END_TIME_IN_REGIME_TIME[self.regime] * self.regime_time

    @property
    def n_steps(self) -> int:
        return math.ceil(self.end_time / self.dt)

    @property
    def output_every(self) -> int:
        """DEM steps between two output frames: a whole number of coupling intervals,
        so that particle dumps and CFD time directories are written together."""
        interval = self.numerics.coupling_interval
        return max(interval, self.n_steps // self.numerics.n_frames // interval * interval)

    def replace(self, **sections: Any) -> Scene:
        """A copy with whole sections or their fields replaced, e.g. replace(particles={"d_p": 2e-3})."""
        changes: dict[str, Any] = {}
        for key, value in sections.items():
            current = getattr(self, key)
            if isinstance(value, dict) and dataclasses.is_dataclass(current) and not isinstance(current, type):
                changes[key] = dataclasses.replace(current, **value)
            else:
                changes[key] = value
        return dataclasses.replace(self, **changes)

    # --- TOML ---
    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (None values omitted, as TOML has no null)."""
        return _drop_none(dataclasses.asdict(self))

    def to_toml(self) -> str:
        return tomli_w.dumps(self.to_dict())

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Scene:
        sections = {key: kind for key, kind in SECTIONS.items() if key != "fluid"}  # an absent fluid: dry
        known = {"name", "fluid", *sections}
        unknown = set(data) - known
        if unknown:
            raise SceneError(
                f"unknown scene section(s) {sorted(unknown)}; expected {sorted(known)}",
                field=sorted(unknown)[0],
                limit=f"one of {sorted(known)}",
            )
        name = data.get("name", "custom")
        if not isinstance(name, str):
            raise SceneError(f"name = {name!r}: expected a string", field="name", value=name, limit="str")
        kwargs: dict[str, Any] = {"name": name}
        for key, kind in sections.items():
            kwargs[key] = _section(kind, key, data.get(key, {}))
        kwargs["fluid"] = _section(Fluid, "fluid", data["fluid"]) if "fluid" in data else None
        return cls(**kwargs)

    @classmethod
    def load(cls, path: Path) -> Scene:
        """Read a scene file; SceneError (with the file, line and column) for invalid TOML or fields."""
        path = Path(path)
        try:
            with open(path, "rb") as stream:
                data = tomllib.load(stream)
        except FileNotFoundError:
            raise MissingFileError(f"scene file {path} does not exist", path=path) from None
        except IsADirectoryError:
            raise MissingFileError(f"scene file {path} is a folder, not a TOML file", path=path) from None
        except tomllib.TOMLDecodeError as error:
            raise toml_syntax_error(path, error) from None
        except UnicodeDecodeError as error:
            raise SceneError(f"{path}: not a text (UTF-8) file: {error.reason}", path=path) from None
        try:
            return cls.from_dict(data)
        except SceneError as error:
            raise SceneError(
                f"{path}: {error}", field=error.field, value=error.value, limit=error.limit, path=path
            ) from None


def _section(kind: type, name: str, values: Any) -> Any:
    if not isinstance(values, dict):
        raise SceneError(f"{name} = {values!r}: expected a table [{name}]", field=name, value=values, limit="table")
    names = {f.name for f in dataclasses.fields(kind)}
    unknown = set(values) - names
    if unknown:
        raise SceneError(
            f"unknown field(s) {sorted(unknown)} in [{name}]; expected {sorted(names)}",
            field=f"{name}.{sorted(unknown)[0]}",
            limit=f"one of {sorted(names)}",
        )
    return kind(**values)


def accepts(kind: Any, value: object) -> bool:
    """Whether a TOML value fits a field annotation: int, float (an int is a float too), str, X | None."""
    if isinstance(kind, types.UnionType) or typing.get_origin(kind) is typing.Union:
        return any(accepts(k, value) for k in typing.get_args(kind))
    if isinstance(kind, type) and issubclass(kind, Enum):  # a word of TOML: one of the enum's values
        return isinstance(value, str) and value in {member.value for member in kind}
    if kind is type(None):
        return value is None
    if isinstance(value, bool):
        return kind is bool
    if kind is float:
        return isinstance(value, int | float)
    return isinstance(value, kind)


def type_name(kind: Any) -> str:
    """float, int, str, 'float or int' for a union (None left out), 'one of A, B' for an enum."""
    if isinstance(kind, type) and issubclass(kind, Enum):
        return "one of " + ", ".join(member.value for member in kind)
    names = [k.__name__ for k in typing.get_args(kind) if k is not type(None)] if typing.get_args(kind) else []
    return " or ".join(names) if names else getattr(kind, "__name__", str(kind))


def _check_types(kind: type, section: str, values: dict[str, Any]) -> None:
    """SceneError for the first value whose type does not fit its field (d_p = "one": expected float)."""
    hints = typing.get_type_hints(kind)
    for key, value in values.items():
        if not accepts(hints[key], value):
            expected = type_name(hints[key])
            raise SceneError(
                f"{section}.{key} = {value!r}: expected {expected}, got {type(value).__name__}",
                field=f"{section}.{key}",
                value=value,
                limit=expected,
            )


#: The scene's sections of fields (the tables of scene.toml).
SECTIONS: dict[str, type] = {
    "column": Column,
    "domain": Domain,
    "particles": Particles,
    "fluid": Fluid,
    "numerics": Numerics,
}


def field_types() -> dict[str, Any]:
    """Every scene field by its dotted name (``particles.youngs_modulus``) with its type annotation."""
    return {
        f"{section}.{name}": kind
        for section, cls in SECTIONS.items()
        for name, kind in typing.get_type_hints(cls).items()
    }


def _drop_none(data: dict[str, Any]) -> dict[str, Any]:
    return {k: _drop_none(v) if isinstance(v, dict) else v for k, v in data.items() if v is not None}


# --- validation ---------------------------------------------------------------


def _require(condition: bool, field_name: str, value: object, limit: str) -> None:
    if not condition:
        raise SceneError(f"{field_name} = {value!r}: {limit}", field=field_name, value=value, limit=limit)


def validate(scene: Scene) -> None:
    """Raise SceneError for the first invalid field of a scene (wrong type, then out of range)."""
    c, d, p, n = scene.column, scene.domain, scene.particles, scene.numerics
    for section in SECTIONS:
        obj = getattr(scene, section)
        if obj is not None:
            _check_types(type(obj), section, dataclasses.asdict(obj))
            for name, value in dataclasses.asdict(obj).items():
                if isinstance(value, float):  # TOML has inf and nan; no scene number may be either
                    _require(math.isfinite(value), f"{section}.{name}", value, "must be a finite number")
    for section, obj in (("column", c), ("domain", d), ("particles", p)):
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if f.name != "sigma_d" and value is not None:
                _require(value > 0, f"{section}.{f.name}", value, "must be > 0")
    _require(0 <= p.sigma_d < 0.4, "particles.sigma_d", p.sigma_d, "must be in [0, 0.4)")
    _require(
        c.solid_fraction_tolerance <= 0.05,
        "column.solid_fraction_tolerance",
        c.solid_fraction_tolerance,
        "must be in (0, 0.05]",
    )
    if c.solid_fraction is not None:
        _require(
            PHI_RANGE[0] <= c.solid_fraction <= PHI_RANGE[1],
            "column.solid_fraction",
            c.solid_fraction,
            f"must be in [{PHI_RANGE[0]}, {PHI_RANGE[1]}] (the packing protocol's calibrated range, scene/packing.py)",
        )
        for name in ("friction_pour", "rolling_friction_pour"):
            _require(
                getattr(p, name) is None,
                f"particles.{name}",
                getattr(p, name),
                "must be left out with column.solid_fraction (the protocol chooses it)",
            )
    _require(p.poisson_ratio < 0.5, "particles.poisson_ratio", p.poisson_ratio, "must be < 0.5")
    _require(p.restitution <= 1, "particles.restitution", p.restitution, "must be in (0, 1]")
    if scene.fluid is not None:
        fluid = scene.fluid
        _require(
            c.gate_speed is None,
            "column.gate_speed",
            c.gate_speed,
            "must be left out in a scene with a fluid (the coupled fluid has no moving wall; the gate is removed at "
            "once)",
        )
        _require(fluid.rho_f > 0, "fluid.rho_f", fluid.rho_f, "must be > 0")
        _require(fluid.mu_f > 0, "fluid.mu_f", fluid.mu_f, "must be > 0 for a scene with a fluid")
        _require(
            fluid.rho_f < p.rho_p,
            "fluid.rho_f",
            fluid.rho_f,
            f"must be < particles.rho_p = {p.rho_p!r} (grains must sink)",
        )
    # The column, and the pour that builds it, must fit inside the box.
    _require(c.l_i < d.L, "column.l_i", c.l_i, f"must be < domain.L = {d.L!r} (column longer than the box)")
    _require(
        p.d_b + c.h_i * POUR_HEIGHT_FACTOR <= d.H,
        "column.h_i",
        c.h_i,
        f"must be <= (domain.H - particles.d_b) / {POUR_HEIGHT_FACTOR} = {(d.H - p.d_b) / POUR_HEIGHT_FACTOR:.4g} "
        f"(the pour that builds the column fills {POUR_HEIGHT_FACTOR} h_i over the base)",
    )
    _require(d.W >= 3 * (1 + 2 * p.sigma_d), "domain.W", d.W, "must hold at least 3 of the largest particles")
    _require(float(d.W).is_integer(), "domain.W", d.W, "must be a whole number of base diameters (periodic width)")
    _require(n.cell_size > 0, "numerics.cell_size", n.cell_size, "must be > 0")
    for name in ("L", "H", "W"):
        cells = getattr(d, name) / n.cell_size
        _require(
            abs(cells - round(cells)) < 1e-9,
            f"domain.{name}",
            getattr(d, name),
            f"must be a whole multiple of numerics.cell_size = {n.cell_size!r}",
        )
    _require(n.coupling_interval >= 1, "numerics.coupling_interval", n.coupling_interval, "must be >= 1")
    _require(n.n_frames >= 2, "numerics.n_frames", n.n_frames, "must be >= 2")
    _require(n.n_procs >= 1, "numerics.n_procs", n.n_procs, "must be >= 1")
    _require(n.seed > 0, "numerics.seed", n.seed, "must be a positive integer")
    if n.end_time is not None:
        _require(n.end_time > 0, "numerics.end_time", n.end_time, "must be > 0")
    if n.dt is not None:
        _require(n.dt > 0, "numerics.dt", n.dt, "must be > 0")
        limit = scene.step_limit
        _require(
            n.dt <= limit.limit,
            "numerics.dt",
            n.dt,
            f"exceeds the DEM stability limit {limit.limit:.3g} s ({limit.governed_by})",
        )


#: Height of the pour region in units of h_i: particles are inserted loosely
#: (solid fraction ~0.35) and settle to ~0.56 before the column is trimmed at h_i.
POUR_HEIGHT_FACTOR = 2.0
