"""The CFD half of a CFD-DEM case: OpenFOAM dictionaries for cfdemSolverPiso, and the Allrun scripts.

A scene with a fluid becomes ``case_dir/CFD`` (mesh, solver, coupling and field
dictionaries rendered from ``case_templates/CFD/**.j2``) plus ``case_dir/Allrun``
and ``case_dir/Allrun.parallel``. The DEM scripts (``case_dir/DEM``) are rendered
by cfdem_collapse.case.render; what they must agree on with the CFD side is in
the :class:`CfdPlan` (``implicit_force``, ``processor_grid``, ``coupling_interval``,
``n_dem_steps``, ``write_every_dem_steps``), which the runner and the built-in
coupler read too.

The solver is CFDEMcoupling-PUBLIC 3.8.x ``cfdemSolverPiso`` with the model-A
formulation of J19 Appendix C.1 (eq. C.1a: the fluid sees eps grad p). Source
files named below are those of CFDEMcoupling-PUBLIC
(``applications/solvers/cfdemSolverPiso/``, and the sub-models under
``src/lagrangian/cfdemParticle/subModels/``) and of LIGGGHTS-PUBLIC
(``src/fix_cfd_coupling_force_implicit.cpp``); the tutorials are
``tutorials/cfdemSolverPiso/settlingTestMPI`` and ``ErgunTestMPI``.

How OpenFOAM utilities are run on Debian: see cfdem_collapse.run.solver_env.
"""

from __future__ import annotations

import math
import stat
from dataclasses import dataclass
from pathlib import Path

from cfdem_collapse.case import paths
from cfdem_collapse.case.templates import TEMPLATE_DIR, render, template_vars, write_files
from cfdem_collapse.errors import CfdCaseError
from cfdem_collapse.scene import physics, scaling
from cfdem_collapse.scene.definition import ContinuityForm, ModelType, Scene

__all__ = ["CfdCaseError", "CfdPlan", "cfd_files", "cfd_plan", "render_cfd"]

#: Scripts rendered next to CFD/ (templates at the top of TEMPLATE_DIR).
SCRIPT_TEMPLATES = ("Allrun.j2", "Allrun.parallel.j2")

#: Lower clip of the divided voidfraction model (dividedVoidFraction.C: alphaMin).
#: Below ~0.3 the eps^-chi of Di Felice's drag stiffens K_sl and the pressure
#: equation (cfdemSolverPiso.C) diverges; settlingTestMPI uses 0.3, and
#: 0.3 is also where DiFeliceDrag.C clamps the interpolated voidfraction. It
#: lies below the voidfraction of a random close packing (1 - 0.64 = 0.36) and
#: well below the column's 1 - 0.56 = 0.44 (J19 section 3.1), so it only cuts
#: the cell-scale noise of the divided model, never the packing itself.
#: dividedVoidFraction.C accepts [0.01, 1].
ALPHA_MIN = 0.3

#: Fluid values at a grain in drag, gradP and viscous forces: those of its centre cell (False, the force
#: models' default in CFDEMcoupling, and what the built-in coupler computes) or interpolated to its position
#: (True: cellPoint; ErgunTestMPI's choice). Measured against the built-in coupler from the same grains:
#: with True cfdemSolverPiso's Ksl is 0.78 of the built-in's in the column's top cells and 0.45 in the base
#: layer's (interpolated eps and U), with False they agree to 1% (docs/validation.md).
FORCE_INTERPOLATION = False

#: Drag handed to LIGGGHTS as K (uf - v), re-evaluated with the current v at
#: every DEM step (implForceDEM true + couple/cfd/force/implicit), instead of a
#: force frozen for the N DEM steps of a coupling interval. It is the 3.8.1
#: default of DiFeliceDrag.C (implForceDEM), so it is used for every scene;
#: the CfdPlan reports T_c / tau_p.
IMPLICIT_DRAG = True
#: The LIGGGHTS force fix the DEM script must use with each choice: implForceDEM
#: true sends per-atom Ksl and uf, which only couple/cfd/force/implicit registers
#: (fix_cfd_coupling_force_implicit.cpp; plain couple/cfd/force makes the run
#: fail with "could not find property Ksl").
#: `CrankNicolson a` integrates the Ksl part as v' = (v + k (uf - (1 - a) v)) / (1 + k a),
#: k = Ksl dt / (2 m) (fix_cfd_coupling_force_implicit.cpp). a = 1 (backward Euler) damps any k: v' -> uf as
#: k -> inf. a = 0.5 is A- but not L-stable (v' -> 2 uf - v: a stiff grain rings),
#: and the default explicit form blows up for K dt / m > 2. Grains with
#: tau_p = T_c/10 in a packed column (Di Felice's eps^(1 - chi) makes K ~10 x
#: Stokes there) need it: both weaker forms lose them (tests/coupler/test_hard_cases.py).
DEM_FORCE_FIX = {True: "couple/cfd/force/implicit CrankNicolson 1.0", False: "couple/cfd/force"}
#: checkCouplingInterval.C's limit on T_c / tau_p (maxAccNr).
MAX_COUPLING_TO_RESPONSE_TIME = 0.1
#: checkCouplingInterval.C's lower limit on V_cell / V_p.
MIN_CELL_TO_PARTICLE_VOLUME = 3.0

#: PISO pressure correctors: settlingTestMPI and ErgunTestMPI both use 4 (their system/fvSolution).
N_CORRECTORS = 4
#: The box mesh is orthogonal, so no non-orthogonal correction (settlingTestMPI: 0).
N_NON_ORTHOGONAL_CORRECTORS = 0

#: Names of the mesh patches: the four walls and the periodic pair of the width z.
WALL_PATCHES = ("left", "right", "bottom", "top")
CYCLIC_PATCHES = ("front", "back")


# --- derived quantities -------------------------------------------------------


def cell_counts(scene: Scene) -> tuple[int, int, int]:
    """Cells (nx, ny, nz) of the box mesh: domain size / cell_size, both in d_p.

    Scene validation guarantees whole numbers (domain.L, H, W are multiples of
    numerics.cell_size); J19 section 3.1 uses cells of 2 d_p.
    """
    d, h = scene.domain, scene.numerics.cell_size
    nx, ny, nz = (int(round(length / h)) for length in (d.L, d.H, d.W))
    return nx, ny, nz


def processor_grid(n_procs: int, cells: tuple[int, int, int]) -> tuple[int, int, int]:
    """Processor grid (a, b, c) with a b c = n_procs, for decomposePar and LIGGGHTS `processors`.

    Each prime factor of n_procs, largest first, splits the axis whose
    subdomains are currently thickest (in cells), x preferred on ties, then y,
    then z. That keeps subdomains near-cubic (small halo for both the CFD and
    the DEM) and, for small counts, splits along x, the long flow direction.
    Raises CfdCaseError if a subdomain would get no cell layer (a zero-cell
    processor mesh is fatal: cfdTools/sanityChecks/level0_Cloud.H).
    """
    if n_procs < 1:
        raise CfdCaseError(f"numerics.n_procs = {n_procs!r}: must be >= 1")
    factors, rest, p = [], n_procs, 2
    while rest > 1:
        while rest % p == 0:
            factors.append(p)
            rest //= p
        p += 1
    grid = [1, 1, 1]
    for factor in sorted(factors, reverse=True):
        axis = max(range(3), key=lambda i: (cells[i] / grid[i], -i))
        grid[axis] *= factor
    for i, name in enumerate("xyz"):
        if grid[i] > cells[i]:
            raise CfdCaseError(
                f"numerics.n_procs = {n_procs}: the processor grid {tuple(grid)} splits {name} into {grid[i]} "
                f"parts but the mesh has only {cells[i]} cells along {name}"
            )
    return (grid[0], grid[1], grid[2])


def force_models(scene: Scene) -> list[physics.Model]:
    """Force models of couplingProperties (physics.select_physics); CfdCaseError for a dry scene."""
    plan = physics.select_physics(scene)
    if not plan.fluid:
        raise CfdCaseError(f"scene {scene.name!r} has no CFD: {plan.reason}")
    return list(plan.models)


@dataclass(frozen=True)
class CfdPlan:
    """Every variable of the CFD templates and Allrun scripts, derived from a scene (SI units).

    Also what the runner (processes, end time) and the built-in coupler (mesh,
    fluid, steps) read; x is the flow direction, y vertical, z the periodic width.
    """

    scene_name: str
    regime: str
    physics_reason: str
    # geometry and mesh
    L: float
    H: float
    W: float
    nx: int
    ny: int
    nz: int
    n_cells: int
    cell_size: float
    wall_patches: tuple[str, ...]
    cyclic_patches: tuple[str, ...]
    # time
    dem_dt: float
    coupling_interval: int
    dt: float
    n_cfd_steps: int
    n_dem_steps: int
    end_time: float
    write_every_cfd_steps: int
    write_every_dem_steps: int
    write_interval_time: float
    # fluid
    rho_f: float
    mu_f: float
    nu: float
    g: tuple[float, float, float]
    # coupling
    model_type: ModelType
    force_models: tuple[physics.Model, ...]
    force_model_names: tuple[str, ...]
    alpha_min: float
    ddt_voidfraction: ContinuityForm
    interpolation: bool
    implicit_force: bool
    dem_force_fix: str
    virtual_mass: bool
    c_virtual_mass: float
    coupling_to_response_time: float
    max_coupling_to_response_time: float
    cell_to_particle_volume: float
    min_cell_to_particle_volume: float
    # paths: the DEM script seen from CFD/, the checkpoint cfdemSolverPiso writes, and the Allrun's
    liggghts_path: str
    liggghts_restart_dir: str
    checkpoint_name: str
    logs_dir: str
    packing_file: str
    packing_checkpoint: str
    restart_dir: str
    # PISO
    n_correctors: int
    n_non_orthogonal_correctors: int
    # parallel
    n_procs: int
    processor_grid: tuple[int, int, int]
    processors: str


def cfd_plan(scene: Scene) -> CfdPlan:
    """The CFD half of a scene's case.

    Time stepping (dataExchangeModel.C, checkTSsize): the CFD step is
    dt_CFD = N dt_DEM with N = numerics.coupling_interval, so CFDEM's
    timeStepFraction is 1 and "Coupling time ... not a multiple of CFD
    time-step" cannot happen. The CFD writes every k = max(1, round(output_every / N))
    CFD steps (writeControl timeStep: exact, no floating-point time comparison);
    that is write_every_dem_steps = k N DEM steps, equal to scene.output_every
    when N divides it. The run lasts n_cfd_steps = ceil(n_steps / (k N)) k CFD
    steps, i.e. scene.end_time rounded up to a whole number of frames, so the
    last state is written.

    Raises CfdCaseError for a scene without CFD (see render_cfd for the dry case).
    """
    models = force_models(scene)
    assert scene.fluid is not None  # force_models refused dry scenes
    fluid, n = scene.fluid, scene.numerics
    length, height, width = scene.size
    nx, ny, nz = cell_counts(scene)
    grid = processor_grid(n.n_procs, (nx, ny, nz))

    coupling = n.coupling_interval
    dt_cfd = coupling * scene.dt
    write_every_cfd_steps = max(1, round(scene.output_every / coupling))
    frame_dem_steps = write_every_cfd_steps * coupling
    n_frames = math.ceil(scene.n_steps / frame_dem_steps)
    n_cfd_steps = n_frames * write_every_cfd_steps

    p = scene.particles
    # particle response time: the shorter of the Stokes and the inertial one (J19 eqs. 6, 9)
    tau_p = min(
        scaling.tau_viscous(p.d_p, p.rho_p, fluid.mu_f),
        scaling.tau_inertial(p.d_p, p.rho_p, fluid.rho_f),
    )
    cell = n.cell_size * scene.d_p
    names = tuple(m.name for m in models)
    return CfdPlan(
        scene_name=scene.name,
        regime=scene.regime.value,
        physics_reason=physics.select_physics(scene).reason,
        L=length,
        H=height,
        W=width,
        nx=nx,
        ny=ny,
        nz=nz,
        n_cells=nx * ny * nz,
        cell_size=cell,
        wall_patches=WALL_PATCHES,
        cyclic_patches=CYCLIC_PATCHES,
        dem_dt=scene.dt,
        coupling_interval=coupling,
        dt=dt_cfd,
        n_cfd_steps=n_cfd_steps,
        n_dem_steps=n_cfd_steps * coupling,
        end_time=n_cfd_steps * dt_cfd,
        write_every_cfd_steps=write_every_cfd_steps,
        write_every_dem_steps=frame_dem_steps,
        write_interval_time=frame_dem_steps * scene.dt,
        rho_f=fluid.rho_f,
        mu_f=fluid.mu_f,
        nu=fluid.mu_f / fluid.rho_f,
        g=(0.0, -scaling.G, 0.0),
        model_type=fluid.model_type,
        force_models=tuple(models),
        force_model_names=names,
        alpha_min=ALPHA_MIN,
        ddt_voidfraction=fluid.ddt_voidfraction,
        interpolation=FORCE_INTERPOLATION,
        implicit_force=IMPLICIT_DRAG,
        dem_force_fix=DEM_FORCE_FIX[IMPLICIT_DRAG],
        virtual_mass="virtualMassForce" in names,
        c_virtual_mass=physics.C_VIRTUAL_MASS,
        coupling_to_response_time=coupling * scene.dt / tau_p,
        max_coupling_to_response_time=MAX_COUPLING_TO_RESPONSE_TIME,
        cell_to_particle_volume=cell**3 / (math.pi / 6.0 * p.d_p**3),
        min_cell_to_particle_volume=MIN_CELL_TO_PARTICLE_VOLUME,
        liggghts_path=paths.from_cfd(paths.DEM / "in.liggghts_run"),
        liggghts_restart_dir=paths.from_cfd(paths.RESTART_DIR),
        checkpoint_name=paths.CFDEM_CHECKPOINT.name,
        logs_dir=str(paths.LOGS),
        packing_file=str(paths.PACKING),
        packing_checkpoint=str(paths.PACKING_CHECKPOINT),
        restart_dir=str(paths.RESTART_DIR),
        n_correctors=N_CORRECTORS,
        n_non_orthogonal_correctors=N_NON_ORTHOGONAL_CORRECTORS,
        n_procs=n.n_procs,
        processor_grid=grid,
        processors=" ".join(str(i) for i in grid),
    )


# --- rendering ----------------------------------------------------------------


def cfd_templates() -> list[str]:
    """Template names (relative to TEMPLATE_DIR) that render_cfd renders."""
    cfd = sorted(str(p.relative_to(TEMPLATE_DIR)) for p in (TEMPLATE_DIR / "CFD").rglob("*.j2"))
    return cfd + list(SCRIPT_TEMPLATES)


def cfd_files(scene: Scene, case_dir: Path) -> dict[Path, str]:
    """The CFD dictionaries (case_dir/CFD/<path> for every case_templates/CFD/<path>.j2) and the
    Allrun scripts of a scene, rendered but not written; {} for a scene without CFD (dry, or
    free-fall regime: see physics.select_physics)."""
    if not physics.select_physics(scene).fluid:
        return {}
    variables = template_vars(cfd_plan(scene))
    return {case_dir / name.removesuffix(".j2"): render(name, variables) for name in cfd_templates()}


def make_scripts_executable(written: list[Path], case_dir: Path) -> None:
    """chmod +x the Allrun scripts among the written files."""
    scripts = {case_dir / name.removesuffix(".j2") for name in SCRIPT_TEMPLATES}
    for target in written:
        if target in scripts:
            target.chmod(target.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)


def render_cfd(scene: Scene, case_dir: Path) -> list[Path]:
    """Render the CFD dictionaries and the executable Allrun scripts of a scene into case_dir.

    Returns the written paths ([] for a scene without CFD). Re-rendering the
    same scene is a no-op; an existing file with different content raises
    CaseExistsError before anything is written (a rendered case is immutable).
    """
    written = write_files(cfd_files(scene, case_dir))
    make_scripts_executable(written, case_dir)
    return written
