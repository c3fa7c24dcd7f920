"""A DPMFoam (OpenFOAM v1912) case equivalent to one of our rendered column-collapse cases.

Benchmark fixture: OpenFOAM's own CFD-DEM solver DPMFoam on the scene of a
case rendered by `cfdem_collapse.case.render.render_case`, so that a benchmark can
set our coupler's speed against it. `make_dpmfoam_case(case_dir, out, end_time)`
reads DIR/scene.toml, DIR/CFD/system/blockMeshDict and the packing
DIR/DEM/post/packing.restart (built by `liggghts -in in.liggghts_init` in
DIR/DEM) and writes a DPMFoam case in `out`:

- mesh: our blockMeshDict, copied unchanged (same box, cells, patches; front/back
  stay cyclic: v1912's pairCollision refers particles across cyclic patches
  through its InteractionLists/globalIndexAndTransform, and tracking carries
  parcels through them: two overlapping grains at z = 0.4 mm and 9.6 mm repel each
  other with equal and opposite z velocities);
- fluid: continuousPhase water, rho.water = rho_f, nu = mu_f / rho_f, laminar,
  no-slip walls, fixedFluxPressure on the walls, pRefCell 0 (closed box);
- grains: the packing's type-1 particles, injected at t = 0 by one
  manualInjection model per diameter class (a fixedValue size distribution
  each, since manualInjection samples one distribution for all its positions),
  parcelBasisType fixed, nParticle 1, U0 = 0. The immobile base layer (type 2)
  is omitted: DPMFoam cannot hold parcels fixed; the floor wall stands for it and
  the grains are lowered by the gap between the lowest grain and the floor
  (`floor_shift`);
- contact: pairSpringSliderDashpot / wallSpringSliderDashpot, Hertz (b = 1.5)
  with E, nu of the scene (walls made of the same material, as our wall/gran
  walls are), mu = friction, alpha = sqrt(5) |ln e| / sqrt(ln^2 e + pi^2): this
  makes DPMFoam's normal dashpot alpha sqrt(m* kN) delta^(1/4) identical to
  LIGGGHTS' hertz damping 2 sqrt(5/6) |beta| sqrt(Sn m*) (Sn = 2 E* sqrt(R* delta),
  kN delta^(3/2) = (4/3) E* sqrt(R*) delta^(3/2) in both codes);
- forces: WenYuDrag (closest to our Di Felice drag: single-sphere drag times
  alpha^-3.65), pressureGradient (rho_f/rho_p m DU/Dt of the water) and gravity
  (OpenFOAM's includes buoyancy: m g (1 - rho_f/rho_p)); alphaMax = 1 - our alphaMin;
- time: deltaT = coupling_interval x dt (our CFD step). DPMFoam sub-cycles the
  collisions adaptively every CFD step: nSubCycles = ceil(deltaT / t_min) with
  t_min = 5.429675 R* (rho / (E* sqrt(2 max|U|)))^(2/5) / collisionResolutionSteps,
  R* = d_min / 4 (v1912 PairSpringSliderDashpot::nSubCycles); it cannot be fixed.
  collisionResolutionSteps is chosen so that the collision step equals our DEM
  dt when the fastest grain moves at sqrt(2 g h_i), the impact speed our dt is
  designed for (scaling.dem_step_limit); slower flows take fewer, longer steps.

Known difference that matters: DPMFoam's alpha.water is the particle volume summed in
the cell of each parcel centre (KinematicCloud::theta, no spreading) and its pressure
equation keeps fvc::ddt(alphac). With d_p / cell = 0.5 a grain crossing a face changes
alpha by ~6 % in one step, and the ddt term drives water jets of several m/s that stir
the grains (mean |v| ~0.1 m/s by 4 ms against ~0.01 m/s in our run, which spreads each
grain's volume (divided) and leaves ddt(voidfraction) out).
"""

from __future__ import annotations

import math
import re
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cfdem_collapse.case.cfd import ALPHA_MIN
from cfdem_collapse.scene.definition import Scene
from cfdem_collapse.scene.scaling import G

#: DPMFoam's name of the continuous phase (fields U.water, alpha.water, ...).
PHASE = "water"
#: v1912 PairSpringSliderDashpot::nSubCycles: pi^(7/5) (5/4)^(2/5).
HERTZ_TIME_COEFF = 5.429675

HEADER = """\
/*--------------------------------*- C++ -*----------------------------------*\\
  Written by benchmarks/dpmfoam/make_case.py (cfdem_collapse) for OpenFOAM v1912
\\*---------------------------------------------------------------------------*/
FoamFile
{{
    version     2.0;
    format      ascii;
    class       {cls};
    location    "{location}";
    object      {name};
}}
"""


@dataclass(frozen=True)
class Packing:
    """Grains of the packing (type 1), SI units."""

    positions: np.ndarray  # (n, 3)
    diameters: np.ndarray  # (n,)
    n_base: int  # type-2 particles left out


def restitution_alpha(e: float) -> float:
    """DPMFoam's dashpot coefficient alpha equal to LIGGGHTS hertz damping for restitution e.

    LIGGGHTS: F_d = 2 sqrt(5/6) |beta| sqrt(2 E* sqrt(R* delta) m*) v_n,
    beta = ln e / sqrt(ln^2 e + pi^2); DPMFoam: F_d = alpha sqrt(m* (4/3) sqrt(R*) E*) delta^(1/4) v_n,
    hence alpha = sqrt(5) |beta|.
    """
    log_e = math.log(e)
    return math.sqrt(5.0) * abs(log_e) / math.sqrt(log_e**2 + math.pi**2)


def effective_modulus(scene: Scene) -> float:
    """E* of two grains (also grain-wall, same material): E / (2 (1 - nu^2))."""
    p = scene.particles
    return p.youngs_modulus / (2.0 * (1.0 - p.poisson_ratio**2))


def collision_resolution_steps(scene: Scene, d_min: float) -> float:
    """collisionResolutionSteps making DPMFoam's collision step = scene.dt at max|U| = sqrt(2 g h_i)."""
    u_rel = 2.0 * math.sqrt(2.0 * G * scene.h_i)  # DPMFoam's worst case: twice the fastest grain
    r_star = d_min / 4.0
    t_col = HERTZ_TIME_COEFF * r_star * (scene.particles.rho_p / (effective_modulus(scene) * math.sqrt(u_rel))) ** 0.4
    # a hair below the exact ratio so that ceil(deltaT / t_min) gives coupling_interval, not one more
    return t_col / scene.dt * (1.0 - 1e-9)


def read_packing(case_dir: Path, liggghts: str = "liggghts") -> Packing:
    """Particles of DIR/DEM/post/packing.restart, via a LIGGGHTS script that dumps id type x y z radius."""
    scene = Scene.load(case_dir / "scene.toml")
    restart = (case_dir / "DEM" / "post" / "packing.restart").resolve()
    if not restart.is_file():
        raise FileNotFoundError(f"{restart}: run `liggghts -in in.liggghts_init` in {case_dir / 'DEM'} first")
    p = scene.particles
    with tempfile.TemporaryDirectory(prefix="dump_packing.") as tmp:
        script = Path(tmp) / "in.dump_packing"
        # the materials and pair style are those of in.liggghts_run: LIGGGHTS needs them to run 0 steps
        script.write_text(
            f"""units           si
atom_modify     map array
processors      1 1 1
read_restart    {restart}
newton          off
communicate     single vel yes
neighbor        0.0003 bin
fix             m1 all property/global youngsModulus peratomtype {p.youngs_modulus} {p.youngs_modulus}
fix             m2 all property/global poissonsRatio peratomtype {p.poisson_ratio} {p.poisson_ratio}
fix             m3 all property/global coefficientRestitution peratomtypepair 2 {" ".join([str(p.restitution)] * 4)}
fix             m4 all property/global coefficientFriction peratomtypepair 2 {" ".join([str(p.friction)] * 4)}
pair_style      gran model hertz tangential history
pair_coeff      * *
timestep        {scene.dt!r}
dump            d all custom 1 packing.dump id type x y z radius
dump_modify     d sort id
run             0
"""
        )
        proc = subprocess.run(
            [liggghts, "-in", script.name, "-log", "log.dump"],
            cwd=tmp,
            stdin=subprocess.DEVNULL,
            capture_output=True,
            text=True,
            check=False,
        )
        dump = Path(tmp) / "packing.dump"
        if proc.returncode != 0 or not dump.is_file():
            raise RuntimeError(f"LIGGGHTS could not dump {restart}:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
        lines = dump.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("ITEM: ATOMS")) + 1
    data = np.array([[float(v) for v in line.split()] for line in lines[start:] if line.strip()])
    grains = data[data[:, 1] == 1]
    return Packing(grains[:, 2:5].copy(), 2.0 * grains[:, 5], int(np.sum(data[:, 1] == 2)))


# ---------------------------------------------------------------------------------------------
# dictionaries


def _foam(cls: str, location: str, name: str, body: str) -> str:
    return HEADER.format(cls=cls, location=location, name=name) + body.rstrip() + "\n"


def _cloud_properties(scene: Scene, packing: Packing, classes: list[tuple[float, str]], n_res: float) -> str:
    p = scene.particles
    alpha = restitution_alpha(p.restitution)
    d_max = float(packing.diameters.max())
    injections = "\n".join(
        f"""        {name}
        {{
            type            manualInjection;
            massTotal       0;      // unused with parcelBasisType fixed
            parcelBasisType fixed;
            nParticle       1;      // one grain per parcel
            SOI             0;
            positionsFile   "{name}Positions";
            U0              (0 0 0);
            sizeDistribution
            {{
                type        fixedValue;
                fixedValueDistribution
                {{
                    value   {d!r};
                }}
            }}
        }}"""
        for d, name in classes
    )
    wall_coeffs = f"""            useEquivalentSize   no;
            collisionResolutionSteps {n_res!r};
            // walls of the grains' material, as our wall/gran walls (material type 1)
            youngsModulus   {p.youngs_modulus!r};
            poissonsRatio   {p.poisson_ratio!r};
            alpha           {alpha!r};
            b               1.5;
            mu              {p.friction!r};
            cohesionEnergyDensity 0;"""
    body = f"""// Scene {scene.name}: {len(packing.diameters)} grains of the packing, base layer ({packing.n_base}
// immobile grains) replaced by the floor wall. SI units; x = flow, y = up, z = periodic width.
solution
{{
    active          true;
    coupled         true;       // two-way: parcel forces go back to the water
    transient       yes;
    cellValueSourceCorrection off;
    maxCo           0.3;
    interpolationSchemes
    {{
        rho.{PHASE}     cell;
        U.{PHASE}       cellPoint;
        mu.{PHASE}      cell;
        alpha.{PHASE}   cell;
        DUcDt           cellPoint;
    }}
    integrationSchemes
    {{
        U               Euler;
    }}
    sourceTerms
    {{
        schemes
        {{
            U           semiImplicit 1;
        }}
    }}
}}

constantProperties
{{
    parcelTypeId    1;
    rhoMin          1e-15;
    minParcelMass   1e-15;
    rho0            {p.rho_p!r};
    youngsModulus   {p.youngs_modulus!r};
    poissonsRatio   {p.poisson_ratio!r};
    constantVolume  false;
    // alpha.{PHASE} >= 1 - alphaMax = our voidfraction clip alphaMin
    alphaMax        {1.0 - ALPHA_MIN!r};
}}

subModels
{{
    particleForces
    {{
        // Di Felice is not in v1912; Wen & Yu (alpha^-3.65 times a single-sphere drag) is the closest
        WenYuDrag
        {{
            alphac      alpha.{PHASE};
        }}
        // m rho_f/rho_p DU/Dt of the water (stands for our gradPForce + viscForce)
        pressureGradient
        {{
            U           U.{PHASE};
        }}
        // m g (1 - rho_f/rho_p): gravity with buoyancy (our Archimedes)
        gravity;
    }}

    injectionModels
    {{
        // one manualInjection per diameter class: the distribution is sampled once per position,
        // so a fixedValue per model gives every grain its packing diameter
{injections}
    }}

    dispersionModel none;

    // only reached if a parcel centre crosses a wall face (contacts are the collision model's)
    patchInteractionModel standardWallInteraction;
    standardWallInteractionCoeffs
    {{
        type        rebound;
        e           {p.restitution!r};
        mu          {p.friction!r};
    }}

    heatTransferModel none;
    surfaceFilmModel none;
    stochasticCollisionModel none;
    radiation       off;

    collisionModel  pairCollision;
    pairCollisionCoeffs
    {{
        // neighbour search range: the largest grain diameter
        maxInteractionDistance  {d_max!r};
        writeReferredParticleCloud no;

        // Hertz (b = 1.5), kN = 4/3 sqrt(R*) E*, E* = E/(2(1 - nu^2)); alpha = sqrt(5)|beta(e = {p.restitution})|
        pairModel pairSpringSliderDashpot;
        pairSpringSliderDashpotCoeffs
        {{
            useEquivalentSize   no;
            alpha               {alpha!r};
            b                   1.5;
            mu                  {p.friction!r};
            cohesionEnergyDensity 0;
            // collision step = our DEM dt {scene.dt!r} s when max|U| = sqrt(2 g h_i)
            collisionResolutionSteps {n_res!r};
        }}

        wallModel wallSpringSliderDashpot;
        wallSpringSliderDashpotCoeffs
        {{
{wall_coeffs}
        }}

        U           U.{PHASE};
    }}
}}

cloudFunctions
{{}}
"""
    return _foam("dictionary", "constant", "kinematicCloudProperties", body)


def _positions(name: str, xyz: np.ndarray) -> str:
    rows = "\n".join(f"({float(x)!r} {float(y)!r} {float(z)!r})" for x, y, z in xyz)
    return _foam("vectorField", "constant", name, f"{len(xyz)}\n(\n{rows}\n)\n")


def _snap_to_classes(diameters: np.ndarray, class_diameters: list[float]) -> np.ndarray:
    """The dumped diameters (6 significant digits) replaced by the scene's class diameters they round to."""
    ref = np.array(class_diameters)
    nearest = ref[np.argmin(np.abs(diameters[:, None] - ref[None, :]), axis=1)]
    if not np.allclose(nearest, diameters, rtol=1e-5, atol=0.0):
        raise ValueError("packing diameters off the scene's diameter classes")
    return nearest


def _patch_names(block_mesh_dict: str) -> tuple[list[str], list[str]]:
    """Wall and cyclic patch names of our blockMeshDict (entries `name { type wall|cyclic; ...}`)."""
    walls = re.findall(r"(\w+)\s*\{\s*type\s+wall\s*;", block_mesh_dict)
    cyclics = re.findall(r"(\w+)\s*\{\s*type\s+cyclic\s*;", block_mesh_dict)
    return walls, cyclics


def _boundary(walls: list[str], cyclics: list[str], wall_entry: str) -> str:
    entries = [f"    {w}\n    {{\n{wall_entry}    }}" for w in walls]
    entries += [f"    {c}\n    {{\n        type            cyclic;\n    }}" for c in cyclics]
    return "boundaryField\n{\n" + "\n".join(entries) + "\n}\n"


def _control_dict(scene: Scene, end_time: float, write_every: int) -> str:
    dt_cfd = scene.numerics.coupling_interval * scene.dt
    body = f"""application     DPMFoam;
startFrom       startTime;
startTime       0;
stopAt          endTime;
endTime         {end_time!r};
// our CFD step: couplingInterval x DEM dt = {scene.numerics.coupling_interval} x {scene.dt!r} s
deltaT          {dt_cfd!r};
adjustTimeStep  no;
maxCo           1;
writeControl    timeStep;
writeInterval   {write_every};
purgeWrite      0;
writeFormat     ascii;
writePrecision  10;
writeCompression off;
timeFormat      general;
timePrecision   12;
runTimeModifiable no;
"""
    return _foam("dictionary", "system", "controlDict", body)


def _fv_schemes() -> str:
    body = f"""ddtSchemes
{{
    default         Euler;
}}
gradSchemes
{{
    default         Gauss linear;
}}
divSchemes
{{
    default         Gauss linear;
    // convection as ours (div(phi,U) Gauss limitedLinearV 1)
    div(alphaPhi.{PHASE},U.{PHASE}) Gauss limitedLinearV 1;
}}
laplacianSchemes
{{
    default         Gauss linear corrected;
}}
interpolationSchemes
{{
    default         linear;
}}
snGradSchemes
{{
    default         corrected;
}}
"""
    return _foam("dictionary", "system", "fvSchemes", body)


def _fv_solution() -> str:
    body = f"""// linear solvers and PISO corrections as our CFD case (p: PCG/DIC, U: PBiCGStab/DILU, 4 correctors)
solvers
{{
    p
    {{
        solver          PCG;
        preconditioner  DIC;
        tolerance       1e-07;
        relTol          0.05;
    }}
    pFinal
    {{
        $p;
        relTol          0;
    }}
    "U.{PHASE}.*"
    {{
        solver          PBiCGStab;
        preconditioner  DILU;
        tolerance       1e-07;
        relTol          0;
    }}
}}
PIMPLE
{{
    nOuterCorrectors 1;
    nCorrectors     4;
    momentumPredictor yes;
    nNonOrthogonalCorrectors 0;
    // closed box (walls + cyclic): the pressure level needs a reference
    pRefCell        0;
    pRefValue       0;
}}
relaxationFactors
{{
}}
"""
    return _foam("dictionary", "system", "fvSolution", body)


# ---------------------------------------------------------------------------------------------


def make_dpmfoam_case(
    case_dir: Path,
    out: Path,
    end_time: float,
    *,
    write_interval: float | None = None,
    floor_shift: bool = True,
    packing: Packing | None = None,
) -> Path:
    """Write in `out` a DPMFoam case equivalent to our rendered case `case_dir`; return `out`.

    end_time: simulated time [s] (from t = 0, the release). write_interval: time between
    written fields (default: our frame interval, scene.output_every DEM steps; at least one
    write at the end). floor_shift: lower the grains by the gap between the lowest grain and
    the floor, which replaces the base layer (False keeps the packing's heights: the column
    then drops onto the floor). packing: the grains (default: read DIR/DEM/post/packing.restart).
    """
    case_dir, out = Path(case_dir), Path(out)
    scene = Scene.load(case_dir / "scene.toml")
    if scene.fluid is None:
        raise ValueError(f"{case_dir}: a dry scene has no DPMFoam equivalent")
    packing = packing if packing is not None else read_packing(case_dir)
    positions = packing.positions.copy()
    shift = float(np.min(positions[:, 1] - packing.diameters / 2.0)) if floor_shift else 0.0
    positions[:, 1] -= shift

    dt_cfd = scene.numerics.coupling_interval * scene.dt
    n_cfd = max(1, round(end_time / dt_cfd))
    if write_interval is None:
        write_every = scene.output_every // scene.numerics.coupling_interval
    else:
        write_every = max(1, round(write_interval / dt_cfd))
    write_every = min(write_every, n_cfd)

    out.mkdir(parents=True, exist_ok=True)
    for sub in ("0", "constant", "system"):
        (out / sub).mkdir(exist_ok=True)
    files: dict[str, str] = {}

    # mesh: our blockMeshDict, byte for byte
    block_mesh_dict = (case_dir / "CFD" / "system" / "blockMeshDict").read_text()
    files["system/blockMeshDict"] = block_mesh_dict
    walls, cyclics = _patch_names(block_mesh_dict)

    # grains: one positions file and one injection model per diameter class
    diameters = _snap_to_classes(packing.diameters, [d for d, _ in scene.diameter_classes])
    classes: list[tuple[float, str]] = []
    for k, d in enumerate(sorted(set(diameters.tolist()))):
        name = f"class{k}"
        classes.append((d, name))
        files[f"constant/{name}Positions"] = _positions(f"{name}Positions", positions[diameters == d])
    n_res = collision_resolution_steps(scene, float(diameters.min()))
    files["constant/kinematicCloudProperties"] = _cloud_properties(scene, packing, classes, n_res)

    f = scene.fluid
    files["constant/transportProperties"] = _foam(
        "dictionary",
        "constant",
        "transportProperties",
        f"""continuousPhase {PHASE};
rho.{PHASE}       {f.rho_f!r};
transportModel  Newtonian;
// nu = mu_f / rho_f = {f.mu_f!r} / {f.rho_f!r}
nu              {f.mu_f / f.rho_f!r};
""",
    )
    files["constant/g"] = _foam(
        "uniformDimensionedVectorField",
        "constant",
        "g",
        f"dimensions      [0 1 -2 0 0 0 0];\nvalue           (0 {-G!r} 0);\n",
    )
    files[f"constant/turbulenceProperties.{PHASE}"] = _foam(
        "dictionary", "constant", f"turbulenceProperties.{PHASE}", "simulationType  laminar;\n"
    )
    files[f"0/U.{PHASE}"] = _foam(
        "volVectorField",
        "0",
        f"U.{PHASE}",
        "dimensions      [0 1 -1 0 0 0 0];\ninternalField   uniform (0 0 0);\n"
        + _boundary(walls, cyclics, "        type            noSlip;\n"),
    )
    files["0/p"] = _foam(
        "volScalarField",
        "0",
        "p",
        "// kinematic pressure, hydrostatic part included (DPMFoam's water feels g)\n"
        "dimensions      [0 2 -2 0 0 0 0];\ninternalField   uniform 0;\n"
        + _boundary(walls, cyclics, "        type            fixedFluxPressure;\n        value           uniform 0;\n"),
    )
    files["system/controlDict"] = _control_dict(scene, n_cfd * dt_cfd, write_every)
    files["system/fvSchemes"] = _fv_schemes()
    files["system/fvSolution"] = _fv_solution()

    for rel, text in files.items():
        (out / rel).write_text(text)
    summary = {
        "grains": len(diameters),
        "base_grains_omitted": packing.n_base,
        "floor_shift_m": shift,
        "classes": {name: (d, int(np.sum(diameters == d))) for d, name in classes},
        "collision_resolution_steps": n_res,
        "alpha": restitution_alpha(scene.particles.restitution),
        "deltaT": dt_cfd,
        "dem_dt": scene.dt,
        "end_time": n_cfd * dt_cfd,
        "n_cfd_steps": n_cfd,
    }
    (out / "make_case.summary").write_text("\n".join(f"{k} = {v!r}" for k, v in summary.items()) + "\n")
    return out


if __name__ == "__main__":
    import sys

    print(make_dpmfoam_case(Path(sys.argv[1]), Path(sys.argv[2]), float(sys.argv[3])))
