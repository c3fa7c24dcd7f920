"""The CFD half of a CFD-DEM case: OpenFOAM dictionaries for cfdemSolverPiso, and the Allrun scripts.

A scene with a fluid becomes ``case_dir/CFD`` (mesh, solver, coupling and field
dictionaries rendered from ``case_templates/CFD/**.j2``) plus ``case_dir/Allrun``
and ``case_dir/Allrun.parallel``. The DEM scripts (``case_dir/DEM``) are rendered
elsewhere; what they must agree on with the CFD side is exposed by
:func:`cfd_context` (``implicit_force``, ``processor_grid``, ``coupling_interval``,
``n_dem_steps``, ``write_every_dem_steps``).

The solver is CFDEMcoupling-PUBLIC 3.8.x ``cfdemSolverPiso`` with the model-A
formulation of J19 Appendix C.1 (eq. C.1a: the fluid sees eps grad p). "Facts"
below refers to /work/shared/reference/cfdemcoupling-facts.md, which records
what the solver reads and checks; section numbers are those of that file.

How OpenFOAM utilities are run on Debian: see cfdem_collapse.run.solver_env.
"""

from __future__ import annotations

import math
import stat
from pathlib import Path
from typing import Any

from cfdem_collapse.case.templates import TEMPLATE_DIR, render, write_files
from cfdem_collapse.scene import physics, scaling
from cfdem_collapse.scene.definition import Scene

#: Scripts rendered next to CFD/ (templates at the top of TEMPLATE_DIR).
SCRIPT_TEMPLATES = ("Allrun.j2", "Allrun.parallel.j2")

#: Lower clip of the divided voidfraction model. Facts section 8.2 recommends
#: 0.3-0.4 with divided (stiff drag and a diverging pressure equation below),
#: settlingTestMPI uses 0.3, and 0.3 is also where DiFeliceDrag clamps the
#: interpolated voidfraction (facts section 3, item 1). It lies below the
#: voidfraction of a random close packing (1 - 0.64 = 0.36) and well below the
#: column's 1 - 0.56 = 0.44 (J19 section 3.1), so it only cuts the cell-scale
#: noise of the divided model, never the packing itself. The code accepts
#: [0.01, 1] (facts section 2.2).
ALPHA_MIN = 0.3

#: Interpolate fluid values to particle positions (cellPoint / cellPointFace)
#: in drag, gradP and viscous forces, as ErgunTestMPI does; with it DiFelice
#: clamps eps_p to [0.3, 1] (facts sections 3 and 8.2).
FORCE_INTERPOLATION = True

#: Drag handed to LIGGGHTS as K (uf - v), re-evaluated with the current v at
#: every DEM step (implForceDEM true + couple/cfd/force/implicit), instead of a
#: force frozen for the N DEM steps of a coupling interval. It is the 3.8.1
#: default (facts section 2.2), so it is used for every scene; cfd_context
#: reports T_c / tau_p.
IMPLICIT_DRAG = True
#: The LIGGGHTS force fix the DEM script must use with each choice (facts 5.1, 8.5).
#: `CrankNicolson a` integrates the Ksl part as v' = (v + k (uf - (1 - a) v)) / (1 + k a),
#: k = Ksl dt / (2 m) (facts 5.1). a = 1 (backward Euler) damps any k: v' -> uf as
#: k -> inf. a = 0.5 is A- but not L-stable (v' -> 2 uf - v: a stiff grain rings),
#: and the default explicit form blows up for K dt / m > 2. Grains with
#: tau_p = T_c/10 in a packed column (Di Felice's eps^(1 - chi) makes K ~10 x
#: Stokes there) need it: both weaker forms lose them (tests/test_hard_cases.py).
DEM_FORCE_FIX = {True: "couple/cfd/force/implicit CrankNicolson 1.0", False: "couple/cfd/force"}
#: checkCouplingInterval's limit on T_c / tau_p (facts section 5.3).
MAX_COUPLING_TO_RESPONSE_TIME = 0.1
#: checkCouplingInterval's lower limit on V_cell / V_p (facts sections 5.3, 8.2).
MIN_CELL_TO_PARTICLE_VOLUME = 3.0

#: PISO pressure correctors: both verified tutorials use 4 (facts section 1.6).
N_CORRECTORS = 4
#: The box mesh is orthogonal, so no non-orthogonal correction (settlingTestMPI: 0).
N_NON_ORTHOGONAL_CORRECTORS = 0

#: Names of the mesh patches: the four walls and the periodic pair of the width z.
WALL_PATCHES = ("left", "right", "bottom", "top")
CYCLIC_PATCHES = ("front", "back")


class CfdCaseError(ValueError):
    """A scene that cannot be turned into a cfdemSolverPiso case (message says why)."""


# --- derived quantities -------------------------------------------------------


def cell_counts(scene: Scene) -> tuple[int, int, int]:
    """Cells (nx, ny, nz) of the box mesh: domain size / cell_size, both in d_p.

    Scene validation guarantees whole numbers (domain.L, H, W are multiples of
    numerics.cell_size); J19 section 3.1 uses cells of 2 d_p.
    """
    d, h = scene.domain, scene.numerics.cell_size
    return tuple(int(round(length / h)) for length in (d.L, d.H, d.W))  # type: ignore[return-value]


def processor_grid(n_procs: int, cells: tuple[int, int, int]) -> tuple[int, int, int]:
    """Processor grid (a, b, c) with a b c = n_procs, for decomposePar and LIGGGHTS `processors`.

    Each prime factor of n_procs, largest first, splits the axis whose
    subdomains are currently thickest (in cells), x preferred on ties, then y,
    then z. That keeps subdomains near-cubic (small halo for both the CFD and
    the DEM) and, for small counts, splits along x, the long flow direction.
    Raises CfdCaseError if a subdomain would get no cell layer (a zero-cell
    processor mesh is fatal in CFDEMcoupling, facts section 8.15).
    """
    if n_procs < 1:
        raise CfdCaseError(f"n_procs = {n_procs!r}: must be >= 1")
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
                f"n_procs = {n_procs}: the processor grid {tuple(grid)} splits {name} into {grid[i]} "
                f"parts but the mesh has only {cells[i]} cells along {name}"
            )
    return (grid[0], grid[1], grid[2])


def force_models(scene: Scene) -> list[physics.Model]:
    """Force models of couplingProperties (physics.select_physics); CfdCaseError for a dry scene."""
    plan = physics.select_physics(scene)
    if not plan.fluid:
        raise CfdCaseError(f"scene {scene.name!r} has no CFD: {plan.reason}")
    return list(plan.models)


def cfd_context(scene: Scene) -> dict[str, Any]:
    """Every variable of the CFD templates and Allrun scripts, derived from the scene.

    Time stepping (facts section 5.3): the CFD step is Δt_CFD = N Δt_DEM with
    N = numerics.coupling_interval, so CFDEM's timeStepFraction is 1 and
    "Coupling time ... not a multiple of CFD time-step" cannot happen. The CFD
    writes every k = max(1, round(output_every / N)) CFD steps (writeControl
    timeStep: exact, no floating-point time comparison); that is
    write_every_dem_steps = k N DEM steps, equal to scene.output_every when N
    divides it. The run lasts n_cfd_steps = ceil(n_steps / (k N)) k CFD steps,
    i.e. scene.end_time rounded up to a whole number of frames, so the last
    state is written.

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
    cell_to_particle_volume = cell**3 / (math.pi / 6.0 * p.d_p**3)
    names = [m.name for m in models]

    return {
        "scene_name": scene.name,
        "regime": scene.regime.value,
        "physics_reason": physics.select_physics(scene).reason,
        # geometry and mesh (x flow, y vertical, z periodic width)
        "L": length,
        "H": height,
        "W": width,
        "nx": nx,
        "ny": ny,
        "nz": nz,
        "n_cells": nx * ny * nz,
        "cell_size": cell,
        "wall_patches": list(WALL_PATCHES),
        "cyclic_patches": list(CYCLIC_PATCHES),
        # time
        "dem_dt": scene.dt,
        "coupling_interval": coupling,
        "dt": dt_cfd,
        "n_cfd_steps": n_cfd_steps,
        "n_dem_steps": n_cfd_steps * coupling,
        "end_time": n_cfd_steps * dt_cfd,
        "write_every_cfd_steps": write_every_cfd_steps,
        "write_every_dem_steps": frame_dem_steps,
        "write_interval_time": frame_dem_steps * scene.dt,
        # fluid
        "rho_f": fluid.rho_f,
        "mu_f": fluid.mu_f,
        "nu": fluid.mu_f / fluid.rho_f,
        "g": (0.0, -scaling.G, 0.0),
        # coupling
        "model_type": "A",
        "force_models": models,
        "force_model_names": names,
        "alpha_min": ALPHA_MIN,
        "interpolation": FORCE_INTERPOLATION,
        "implicit_force": IMPLICIT_DRAG,
        "dem_force_fix": DEM_FORCE_FIX[IMPLICIT_DRAG],
        "virtual_mass": "virtualMassForce" in names,
        "coupling_to_response_time": coupling * scene.dt / tau_p,
        "max_coupling_to_response_time": MAX_COUPLING_TO_RESPONSE_TIME,
        "cell_to_particle_volume": cell_to_particle_volume,
        "min_cell_to_particle_volume": MIN_CELL_TO_PARTICLE_VOLUME,
        "liggghts_path": "../DEM/in.liggghts_run",
        "liggghts_restart_dir": "../DEM/post/restart",
        # PISO
        "n_correctors": N_CORRECTORS,
        "n_non_orthogonal_correctors": N_NON_ORTHOGONAL_CORRECTORS,
        # parallel
        "n_procs": n.n_procs,
        "processor_grid": grid,
        "processors": " ".join(str(i) for i in grid),
    }


# --- rendering ----------------------------------------------------------------


def cfd_templates() -> list[str]:
    """Template names (relative to TEMPLATE_DIR) that render_cfd renders."""
    cfd = sorted(str(p.relative_to(TEMPLATE_DIR)) for p in (TEMPLATE_DIR / "CFD").rglob("*.j2"))
    return cfd + list(SCRIPT_TEMPLATES)


def render_cfd(scene: Scene, case_dir: Path) -> list[Path]:
    """Render the CFD dictionaries and the Allrun scripts of a scene into case_dir.

    Writes case_dir/CFD/<path> for every case_templates/CFD/<path>.j2 and the
    executable scripts case_dir/Allrun and case_dir/Allrun.parallel; returns the
    written paths. A scene without CFD (dry, or free-fall regime: see
    physics.select_physics) returns [] and writes nothing. Re-rendering the same
    scene is a no-op; an existing file with different content raises
    FileExistsError before anything is written (a rendered case is immutable).
    """
    if not physics.select_physics(scene).fluid:
        return []
    context = cfd_context(scene)
    written = write_files({case_dir / name.removesuffix(".j2"): render(name, context) for name in cfd_templates()})
    for target in written:
        if target.parent == case_dir:
            target.chmod(target.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    return written
