"""Render a scene into a self-describing case folder with the Jinja2 templates.

Layout (cfdem_collapse.case.paths): scene.toml, DEM/in.liggghts_init,
DEM/in.liggghts_run, CFD/ and Allrun (only where the scene needs the fluid),
and after a run DEM/post/, logs/, manifest.json. Rendering is deterministic
for a scene (seeds derive from numerics.seed), and never overwrites a file
with different content: every file is rendered first, then all are checked,
then written, so a refused render writes nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from cfdem_collapse.case import paths
from cfdem_collapse.case.cfd import cfd_files, cfd_plan, make_scripts_executable
from cfdem_collapse.case.templates import render, template_vars, write_files
from cfdem_collapse.errors import CaseExistsError, SceneError
from cfdem_collapse.scene import packing, scaling
from cfdem_collapse.scene.definition import POUR_HEIGHT_FACTOR, Scene
from cfdem_collapse.scene.physics import PhysicsPlan, select_physics
from cfdem_collapse.scene.scaling import t_free_fall

__all__ = [
    "DEM_ONLY_PROCESSORS",
    "DemPlan",
    "DiameterClass",
    "EXPECTED_PACKING",
    "GATE_ELEMENT",
    "LIGGGHTS_E_RANGE",
    "NEIGHBOR_SKIN",
    "POUR_EXCESS",
    "RELAX_FRACTION",
    "RELAX_MIN_FRACTION",
    "RESTARTS",
    "REST_CHECKS",
    "REST_SPEED_FRACTION",
    "SETTLE_FALL_TIMES",
    "SETTLE_MIN_FALL_TIMES",
    "THERMO_LINES",
    "case_files",
    "dem_plan",
    "render_case",
]

#: Solid fraction expected after settling (J19 section 3.1 reports ~0.56) and
#: the excess poured so that the settled column overtops h_i before trimming.
EXPECTED_PACKING = 0.58
POUR_EXCESS = 1.12
#: Settling stage: at most this many free-fall times of the pour height (4 leaves a kinetic energy of
#: ~1e-13 J at h_i = 10 d_p, measured with LIGGGHTS 3.8), at least SETTLE_MIN_FALL_TIMES (the pour lands).
SETTLE_FALL_TIMES = 4.0
SETTLE_MIN_FALL_TIMES = 1.0
#: Rest after trimming: at most this fraction of the settling stage's cap, at least RELAX_MIN_FRACTION of it.
RELAX_FRACTION = 0.25
RELAX_MIN_FRACTION = 0.25 * RELAX_FRACTION
#: Settling and rest end early once the grains' rms speed is below REST_SPEED_FRACTION sqrt(g d_p),
#: tested every REST_CHECKS-th of the settling cap. 0.01 sqrt(g d_p) is 0.2% of the collapse's speed scale
#: sqrt(g h_i) at h_i = 30 d_p; the pour of the paper's column (FM, h_i = 30 d_p, LIGGGHTS 3.8) gets there
#: after 1.4 fall times instead of 4, the trimmed column after 0.25 of the rest cap.
REST_SPEED_FRACTION = 0.01
REST_CHECKS = 40
#: Thermo lines (progress) per run, and restart files per run: a DEM-only run killed between two restarts
#: loses at most 1/RESTARTS of its steps (at h_i = 40 d_p, about 3 min of a 1.5 h release on 2 ranks).
THERMO_LINES = 200
RESTARTS = 30
#: Largest edge of the lifted gate's mesh squares (two triangles each), in units of d_p: LIGGGHTS 3.8 stops with
#: "assertion failed" (region_neighbor_list_I.h) importing a plate of two triangles taller than ~1.8 times the
#: periodic width (a 20 d_p column's gate in a 10 d_p width); a plate of small squares imports at every size.
GATE_ELEMENT = 2.0
#: Neighbour-list skin in units of d_p (LIGGGHTS `neighbor`): larger than the
#: largest grain's displacement between two list rebuilds at dt.
NEIGHBOR_SKIN = 0.3
#: Young's moduli LIGGGHTS accepts in SI units without soft_particles / hard_particles (Pa).
LIGGGHTS_E_RANGE = (5e6, 1e9)
#: LIGGGHTS `processors` grid of a DEM-only run: split the periodic width, over which the column spreads.
DEM_ONLY_PROCESSORS = "1 1 *"


@dataclass(frozen=True)
class DiameterClass:
    """One particletemplate/sphere of the discrete size distribution."""

    diameter: float
    fraction: float


@dataclass(frozen=True)
class DemPlan:
    """Everything the DEM scripts (packing and release) are rendered from, in SI units.

    `coupled` scripts run from CFD/ under cfdemSolverPiso or the built-in
    coupler; the coupling fields are None for a DEM-only scene.
    """

    seeds: tuple[int, ...]
    d_p: float
    rho_p: float
    youngs_modulus: float
    poisson_ratio: float
    restitution: float
    friction: float
    #: grain-wall friction of the release; the walls are then LIGGGHTS material type 3 (`wall_type`)
    wall_friction: float | None
    #: LIGGGHTS atom types: 1 the flowing grains, 2 the base, 3 the walls' material when it has its own
    n_types: int
    wall_type: int
    friction_pour: float
    rolling_friction_pour: float | None
    #: the column's requested solid fraction: the pour's two parameters are then LIGGGHTS variables the runner
    #: sets per attempt (`scene.packing`), friction_pour and rolling_friction_pour their first attempt's values
    solid_fraction: float | None
    d_b: float
    l_i: float
    h_i: float
    trim_height: float
    L: float
    H: float
    W: float
    templates: tuple[DiameterClass, ...]
    n_insert: int
    fill_height: float
    dt: float
    n_settle_steps: int
    n_settle_min_steps: int
    n_relax_steps: int
    n_relax_min_steps: int
    rest_check_steps: int
    rest_speed: float
    rest_speed_fraction: float
    n_steps: int
    output_interval: int
    thermo_interval: int
    restart_interval: int
    processors: str
    coupled: bool
    coupling_interval: int | None
    dem_force_fix: str | None
    #: the gate lifted along +y at gate_speed [m/s] for the release's first gate_lift_steps, then removed
    #: (`Column.gate_speed`; None: removed at once); the plate covers y in [0, gate_height]
    gate_speed: float | None
    gate_lift_steps: int | None
    gate_height: float
    #: the plate in gate_rows (along y) x gate_columns (along z) squares of at most GATE_ELEMENT
    gate_rows: int
    gate_columns: int
    gate_file: str  #: the plate's STL file, relative to DEM/
    # physical constants and LIGGGHTS settings the templates take from the code
    g: float
    skin: float
    e_range: tuple[float, float]
    rayleigh_fraction: float
    hertz_fraction: float
    # paths relative to DEM/ (cfdem_collapse.case.paths)
    packing_file: str
    packing_checkpoint: str
    restart_dir: str
    restart_pattern: str
    checkpoint_file: str
    dump_dir: str
    dump_pattern: str
    resume_env: str

    @property
    def packing_steps(self) -> int:
        """Most steps the packing run takes (settle, then rest after the trim; both may stop earlier)."""
        return self.n_settle_steps + self.n_relax_steps


def _primes_above(start: int, count: int) -> list[int]:
    """`count` primes above `start` (LIGGGHTS wants distinct prime seeds > 10000)."""
    out: list[int] = []
    n = start
    while len(out) < count:
        n += 1
        if n % 2 and all(n % k for k in range(3, math.isqrt(n) + 1, 2)):
            out.append(n)
    return out


def first_setting(scene: Scene) -> packing.Setting | None:
    """The pour's contact parameters of the first packing at the scene's `Column.solid_fraction` (the protocol's
    first attempt, `scene.packing.next_setting`); None for a scene that asks for none."""
    target = scene.column.solid_fraction
    return None if target is None else packing.next_setting([], target, scene.column.solid_fraction_tolerance)


def dem_plan(scene: Scene) -> DemPlan:
    """The DEM scripts' plan of a scene; coupled scenes take the coupling settings from cfd_plan."""
    p = scene.particles
    length, height, width = scene.size
    classes = scene.diameter_classes
    mean_volume = sum(f * math.pi * d**3 / 6.0 for d, f in classes)
    d_b = p.d_b * p.d_p
    pour, target = first_setting(scene), scene.column.solid_fraction
    # a column asked to pack denser than EXPECTED_PACKING gets the grains to fill h_i at its target
    expected = EXPECTED_PACKING if target is None else max(EXPECTED_PACKING, target - 0.03)
    n_insert = math.ceil(POUR_EXCESS * expected * scene.l_i * scene.h_i * width / mean_volume)
    fill_height = d_b + POUR_HEIGHT_FACTOR * scene.h_i
    settle_time = SETTLE_FALL_TIMES * t_free_fall(fill_height, p.rho_p, 0.0)
    n_steps = scene.n_steps
    cfd = cfd_plan(scene) if select_physics(scene).fluid else None
    # the plate covers the column and a grain above it, inside the box wherever it is while it is lifted
    gate_height = min(d_b + scene.h_i + p.d_p, 0.5 * height)
    lift = scene.column.gate_speed
    gate_speed = None if lift is None else lift * math.sqrt(scaling.G * scene.h_i)
    return DemPlan(
        seeds=tuple(_primes_above(10000 + 97 * scene.numerics.seed % 900000, len(classes) + 2)),
        d_p=p.d_p,
        rho_p=p.rho_p,
        youngs_modulus=p.youngs_modulus,
        poisson_ratio=p.poisson_ratio,
        restitution=p.restitution,
        friction=p.friction,
        wall_friction=p.wall_friction,
        n_types=2 if p.wall_friction is None else 3,
        wall_type=1 if p.wall_friction is None else 3,
        friction_pour=pour.friction_pour if pour else (p.friction if p.friction_pour is None else p.friction_pour),
        rolling_friction_pour=pour.rolling_friction_pour if pour else p.rolling_friction_pour,
        solid_fraction=scene.column.solid_fraction,
        d_b=d_b,
        l_i=scene.l_i,
        h_i=scene.h_i,
        trim_height=d_b + scene.h_i,
        L=length,
        H=height,
        W=width,
        templates=tuple(DiameterClass(d, f) for d, f in classes),
        n_insert=n_insert,
        fill_height=fill_height,
        dt=scene.dt,
        n_settle_steps=math.ceil(settle_time / scene.dt),
        n_settle_min_steps=math.ceil(SETTLE_MIN_FALL_TIMES / SETTLE_FALL_TIMES * settle_time / scene.dt),
        n_relax_steps=math.ceil(RELAX_FRACTION * settle_time / scene.dt),
        n_relax_min_steps=math.ceil(RELAX_MIN_FRACTION * settle_time / scene.dt),
        rest_check_steps=math.ceil(settle_time / REST_CHECKS / scene.dt),
        rest_speed=REST_SPEED_FRACTION * math.sqrt(scaling.G * p.d_p),
        rest_speed_fraction=REST_SPEED_FRACTION,
        n_steps=n_steps,
        output_interval=cfd.write_every_dem_steps if cfd else scene.output_every,
        thermo_interval=max(1, n_steps // THERMO_LINES),
        restart_interval=max(1, n_steps // RESTARTS),
        processors=cfd.processors if cfd else DEM_ONLY_PROCESSORS,
        coupled=cfd is not None,
        coupling_interval=cfd.coupling_interval if cfd else None,
        dem_force_fix=cfd.dem_force_fix if cfd else None,
        gate_speed=gate_speed,
        gate_lift_steps=None if gate_speed is None else math.ceil(gate_height / gate_speed / scene.dt),
        gate_height=gate_height,
        gate_rows=math.ceil(gate_height / (GATE_ELEMENT * p.d_p)),
        gate_columns=math.ceil(width / (GATE_ELEMENT * p.d_p)),
        gate_file=paths.from_dem(paths.GATE_MESH),
        g=scaling.G,
        skin=NEIGHBOR_SKIN * p.d_p,
        e_range=LIGGGHTS_E_RANGE,
        rayleigh_fraction=scaling.RAYLEIGH_FRACTION,
        hertz_fraction=scaling.HERTZ_FRACTION,
        packing_file=paths.from_dem(paths.PACKING),
        packing_checkpoint=paths.from_dem(paths.PACKING_CHECKPOINT),
        restart_dir=paths.from_dem(paths.RESTART_DIR),
        restart_pattern=paths.RESTART_PATTERN,
        checkpoint_file=paths.from_dem(paths.CFDEM_CHECKPOINT),
        dump_dir=paths.from_dem(paths.DUMP_DIR),
        dump_pattern=paths.DUMP_PATTERN,
        resume_env=paths.RESUME_ENV,
    )


def case_files(scene: Scene, case: Path) -> dict[Path, str]:
    """Every file of the rendered case and its text (nothing is written); OutputExistsError if `case` is a
    file or inside one."""
    paths.require_folder(case)
    case_paths = paths.CasePaths(case)
    variables = template_vars(dem_plan(scene))
    files = {case_paths.scene: scene.to_toml()}
    for name in ("in.liggghts_init", "in.liggghts_run"):
        files[case_paths.dem / name] = render(f"DEM/{name}.j2", variables)
    if scene.column.gate_speed is not None:
        files[case / paths.GATE_MESH] = render("DEM/gate.stl.j2", variables)
    files.update(cfd_files(scene, case))
    return files


def _same_scene(path: Path, scene: Scene) -> bool:
    try:
        return Scene.load(path) == scene
    except SceneError:
        return False


def render_case(scene: Scene, case: Path) -> PhysicsPlan:
    """Render `scene` into the folder `case`; returns the physics the scene gets.

    Raises OutputExistsError if `case` is a file or inside one, CaseExistsError if it holds another
    scene, CfdCaseError if the scene cannot become a cfdemSolverPiso case; either way nothing is
    written. A case already rendered from the same scene (by this version, or by an earlier one whose
    templates differ, or whose scene.toml lacks a field added since, at a default that keeps the old
    behaviour) keeps its files as they were rendered, so that it resumes as it started; only files it
    lacks (a render that was stopped) are written.
    """
    existing = paths.CasePaths(case).scene
    files = case_files(scene, case)
    if existing.exists():
        if existing.read_text() != scene.to_toml() and not _same_scene(existing, scene):
            raise CaseExistsError(f"{case} holds a different scene ({existing}); choose another --out", path=existing)
        files = {target: text for target, text in files.items() if not target.exists()}
    make_scripts_executable(write_files(files), case)
    return select_physics(scene)
