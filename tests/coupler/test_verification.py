"""Verification of the built-in CFD-DEM coupler on the real LIGGGHTS library.

Each test builds a small LIGGGHTS scene (hosted in-process, or on 2 MPI ranks
through mpirun: tests/coupler/coupled_scenes.py), a FluidSolver on a box mesh,
and couples them with `Coupler`, the same object the collapse runs use.
References are integrated or computed here.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from cfdem_collapse.case import paths
from cfdem_collapse.case.cfd import cfd_plan, cfd_templates
from cfdem_collapse.case.templates import render, template_vars, write_files
from cfdem_collapse.coupler import models
from cfdem_collapse.coupler.dem_library import Liggghts
from cfdem_collapse.coupler.engine import Coupler
from cfdem_collapse.coupler.fluid import Boundaries, FluidSolver
from cfdem_collapse.coupler.models import BoxMesh
from cfdem_collapse.coupler.settings import CouplingSettings
from cfdem_collapse.output.foam_fields import foam_times, read_field
from cfdem_collapse.run.cfdem_build import find_solver
from cfdem_collapse.run.solver_env import foam_env
from cfdem_collapse.scene import presets
from cfdem_collapse.scene.definition import Scene
from tests.conftest import foam, foam_header, granular_box, hertz, liggghts
from tests.coupler.coupled_scenes import on_ranks, settle

#: These tests host libliggghts in the test process. It links Debian's VTK 9.1, whose symbols clash
#: with the PyPI VTK that pyvista loads (a segfault in whichever comes second), so they run in a
#: pytest session of their own (see the Makefile's test target).
pytestmark = [pytest.mark.solver, pytest.mark.liggghts_library]

G = 9.81


def difelice_ode(d: float, rho_p: float, rho_f: float, nu: float, t: np.ndarray) -> np.ndarray:
    """m dv/dt = -(m - rho_f V) g + K(v) (0 - v): Di Felice drag at eps = 1, quiescent fluid."""
    volume = math.pi / 6 * d**3
    mass = rho_p * volume

    def rhs(_t: float, v: np.ndarray) -> list[float]:
        k = models.difelice_coefficient(np.array([d]), np.array([1.0]), np.array([[0, v[0], 0]]), rho_f, nu)[0]
        return [(-(mass - rho_f * volume) * G - k * v[0]) / mass]

    return solve_ivp(rhs, (0, t[-1]), [0.0], t_eval=t, rtol=1e-10, atol=1e-12).y[0]


@pytest.mark.parametrize("n_ranks", [1, 2])
def test_settling_sphere_reaches_difelice_terminal_velocity(tmp_path: Path, n_ranks: int) -> None:
    """CFDEM settlingTestMPI: d = 0.1 mm, rho_p = 3000, rho_f = 10, nu = 1e-5 -> 0.1286 m/s (DiFeliceDrag.C)."""
    d, rho_p, rho_f, nu = 1e-4, 3000.0, 10.0, 1e-5
    run = on_ranks(n_ranks, "settle", tmp_path, d=d, rho_p=rho_p, rho_f=rho_f, nu=nu, t_end=0.15)
    t, vy = run["t"], run["vy"]
    reference = difelice_ode(d, rho_p, rho_f, nu, t)
    assert reference[-1] == pytest.approx(-0.1286, abs=5e-4)
    assert vy[-1] == pytest.approx(reference[-1], rel=0.02)
    # The transient too, once past the first response time.
    late = t > 0.03
    assert np.allclose(vy[late], reference[late], rtol=0.02)


@pytest.mark.parametrize("buoyancy", [True, False])
def test_creeping_sphere_reaches_stokes_velocity(tmp_path: Path, buoyancy: bool) -> None:
    """Re_p ~ 1e-3: the terminal velocity is Stokes' divided by 0.96, Di Felice's Re -> 0 limit (DiFeliceDrag.C).

    Without the Archimedes model the sphere sinks with its full weight: the fluid has no gravity (as in
    cfdemSolverPiso), so its pressure gradient, which gradPForce hands the grains, carries no buoyancy."""
    d, rho_p, rho_f, nu = 1e-4, 3000.0, 1000.0, 1e-4  # mu = 0.1 Pa s
    stokes = (rho_p - rho_f * buoyancy) * G * d**2 / (18 * nu * rho_f)
    vy = settle(tmp_path, d, rho_p, rho_f, nu, t_end=0.002, dt_dem=1e-6, interval=10, buoyancy=buoyancy)["vy"]
    assert stokes * d / nu < 1e-3
    assert -vy[-1] == pytest.approx(stokes / 0.96, rel=0.02)


class PackedCase(NamedTuple):
    """A case whose packing the real LIGGGHTS has built, and its scene."""

    case: Path
    scene: Scene


@pytest.fixture(scope="module")
def settled_bed(tmp_path_factory: pytest.TempPathFactory) -> PackedCase:
    """The packing of a soft inertial column (IM at h_i = 6 d_p, E / 100), built by the real LIGGGHTS."""
    from cfdem_collapse.case.render import render_case

    scene = presets.preset("inertial", "M", 6).replace(particles={"youngs_modulus": 2.5e6})
    case = tmp_path_factory.mktemp("bed") / "IM"
    render_case(scene, case)
    result = subprocess.run(
        ["liggghts", "-in", "in.liggghts_init"], cwd=case / "DEM", capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stdout[-2000:]
    return PackedCase(case, scene)


@pytest.mark.parametrize("n_ranks", [1, 2])
def test_settled_bed_stays_at_rest(settled_bed: PackedCase, n_ranks: int) -> None:
    """A packed column held by its gate in quiescent water: no spurious currents, buoyant weight on the supports.

    The grains are held where the dry packing left them (integration off), so
    any fluid motion is numerical. (Free grains do move a little: switching on
    buoyancy unloads the contacts; that elastic transient, ~1e-3 m/s, decays
    over ~0.1 s and is physics, not a spurious current.) On 2 ranks LIGGGHTS
    splits the column along its periodic width: each rank holds grains.
    """
    from cfdem_collapse.case.cfd import cfd_plan

    case, scene = settled_bed.case, settled_bed.scene
    ctx = cfd_plan(scene)
    bed = on_ranks(n_ranks, "gated_bed", case)
    assert bed["n_local_min"] > 0.3 * bed["n_grains"] / n_ranks
    assert bed["u_max"] < 1e-9  # m/s; the grains' settling velocity is ~0.1 m/s
    assert bed["v_max"] == 0.0
    assert bed["continuity"] < 1e-12
    # The fluid carries exactly the grains' buoyancy, so the supports carry their buoyant weight.
    assert abs(bed["fluid_force_y"] - bed["archimedes"]) < 1e-3 * bed["buoyant_weight"]
    assert bed["eps_min"] >= ctx.alpha_min and bed["eps_max"] <= 1.0


# --- packed and fluidised beds (after CFDEM's tutorial ErgunTestMPI) -----------------------------------
BED_D, BED_RHO_P, BED_RHO_F, BED_NU = 1e-3, 2000.0, 10.0, 1.5e-4  # ErgunTestMPI's grains and fluid
BED_MESH = BoxMesh(4, 16, 4, 2.5e-3)  # 10 x 40 x 10 mm, periodic in x and z
BED_DT, BED_INTERVAL = 1e-5, 50
BED_CONTACTS = hertz(BED_DT, 5e6, 0.45, 0.3)


def bed_script(n_grains: int, seed: int = 15485863) -> str:
    """Pour n monodisperse grains into the periodic box and let them settle on the floor y = 0."""
    L, H, W = (n * BED_MESH.h for n in (BED_MESH.nx, BED_MESH.ny, BED_MESH.nz))
    return (
        granular_box((L, H, W), "p f p", 0.3 * BED_D)
        + BED_CONTACTS
        + f"""
fix floor all wall/gran model hertz tangential history primitive type 1 yplane 0.0
fix roof all wall/gran model hertz tangential history primitive type 1 yplane {H}
fix pts all particletemplate/sphere 15485867 atom_type 1 density constant {BED_RHO_P} radius constant {BED_D / 2}
fix pdd all particledistribution/discrete 32452843 1 pts 1.0
region pour block 0 {L} {BED_D} {0.9 * H} 0 {W} units box
fix ins all insert/pack seed {seed} distributiontemplate pdd insert_every once overlapcheck yes all_in yes &
    vel constant 0 -0.1 0 particles_in_region {n_grains} region pour
fix grav all gravity {G} vector 0 -1 0
fix integr all nve/sphere
run 40000
unfix ins
velocity all set 0 0 0
write_restart bed.restart
"""
    )


@pytest.fixture(scope="module")
def bed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("ergun")
    (folder / "in.bed").write_text(bed_script(1600))
    liggghts(folder, "-in", "in.bed")
    return folder


def bed_run_script(restart: Path | str, frozen: bool) -> str:
    """The bed's coupled DEM script (for the built-in coupler and cfdemSolverPiso alike): the poured bed,
    its walls and gravity, couple/cfd every BED_INTERVAL steps; frozen: no integration (a packed bed)."""
    return f"""
atom_modify map array
read_restart {restart}
newton off
neighbor {0.3 * BED_D} bin
communicate single vel yes
{BED_CONTACTS}fix floor all wall/gran model hertz tangential history primitive type 1 yplane 0.0
fix roof all wall/gran model hertz tangential history primitive type 1 yplane {BED_MESH.ny * BED_MESH.h}
fix grav all gravity {G} vector 0 -1 0
{"" if frozen else "fix integr all nve/sphere"}
fix cfd all couple/cfd couple_every {BED_INTERVAL} mpi
fix cfd2 all couple/cfd/force/implicit{"" if frozen else " CrankNicolson 1.0"}
"""  # (Crank-Nicolson updates v itself, which would set held grains moving with the fluid)


def bed_pressure_drop(p_rows: np.ndarray) -> float:
    """The bed's pressure drop (Pa) from the cell rows' mean pressures (Pa, bottom to top): the bottom
    rows extrapolated to the inlet face y = 0, less the top row."""
    return float(1.5 * p_rows[0] - 0.5 * p_rows[1] - p_rows[-1])


class BedState(NamedTuple):
    """The bed after a coupling step: time, superficial inflow (m/s), pressure drop (Pa), the grains'
    positions (None from cfdemSolverPiso), and the cell rows' (bottom to top) mean voidfraction, Ksl, and
    vertical fluid velocity over the interstitial velocity the inflow makes there (u / eps)."""

    t: float
    u: float
    dp: float
    x: np.ndarray | None
    eps: np.ndarray
    ksl: np.ndarray
    u_ratio: np.ndarray


def bed_state(t: float, u: float, p: np.ndarray, eps: np.ndarray, ksl: np.ndarray, uy: np.ndarray, x=None) -> BedState:
    """A BedState from cell fields of shape (nx, ny, nz); p kinematic (m^2/s^2), as both engines keep it."""
    eps_rows = eps.mean(axis=(0, 2))
    drop = bed_pressure_drop(p.mean(axis=(0, 2)) * BED_RHO_F)
    return BedState(t, u, drop, x, eps_rows, ksl.mean(axis=(0, 2)), uy.mean(axis=(0, 2)) / (u / eps_rows))


def continuum_drop(state: BedState) -> float:
    """The pressure drop (Pa) of the continuum through the state's rows of eps and Ksl with the grains at
    rest: model A's eps dp/dy = -Ksl U, U = u / eps, integrated over the rows."""
    return float(np.sum(state.ksl * state.u / state.eps**2) * BED_MESH.h)


def coupled_bed(folder: Path, u_of_t, t_end: float, frozen: bool, model_type: str = "A"):
    """Run the bed on the built-in coupler under the inflow u_of_t(t) with couplingProperties' modelType;
    yields a BedState after each coupling step."""
    script = folder / ("in.frozen" if frozen else "in.free")
    script.write_text(bed_run_script("bed.restart", frozen))
    mesh = BED_MESH
    settings = CouplingSettings(
        rho_f=BED_RHO_F, nu=BED_NU, dt=BED_DT * BED_INTERVAL, alpha_min=0.1, model_type=model_type
    )
    inflow = Boundaries.bed_inflow(u_of_t(0.0), periodic_x=True)
    fluid = FluidSolver.from_settings((mesh.nx, mesh.ny, mesh.nz), mesh.h, settings, boundaries=inflow)
    coupler = Coupler(fluid, mesh, settings)
    with Liggghts(cwd=folder, log=folder / f"screen_{script.name}.log") as dem:
        dem.file(script)
        dem.run(0)
        for k in range(round(t_end / (BED_DT * BED_INTERVAL))):
            t = k * BED_DT * BED_INTERVAL
            fluid.set_boundaries(Boundaries.bed_inflow(u_of_t(t), periodic_x=True))
            x = dem.positions()
            coupler.advance(dem, BED_INTERVAL)
            yield bed_state(t, u_of_t(t), fluid.p, fluid.alpha, fluid.ksl, fluid.u[..., 1], x)


BED_RAMP = (0.002, 0.1)  # inflow u(t) = 0.002 m/s + 0.1 m/s^2 t: ErgunTestMPI's start, past its 0.02 m/s
BED_RAMP_END = 0.3  # s: to 0.032 m/s, twice the bed's U_mf


def ramped_inflow(t: float) -> float:
    """The fluidisation runs' superficial inflow (m/s) at time t."""
    return BED_RAMP[0] + BED_RAMP[1] * t


def _bed_boundary_field(name: str, cls: str, dimensions: str, internal: str, inlet: str, outlet: str) -> str:
    periodic = "".join(f"    {patch} {{ type cyclic; }}\n" for patch in ("left", "right", "front", "back"))
    return (
        foam_header(name, cls)
        + f"dimensions {dimensions};\ninternalField uniform {internal};\nboundaryField\n{{\n"
        + f"    inlet {{ {inlet} }}\n    outlet {{ {outlet} }}\n{periodic}}}\n"
    )


def cfdem_bed_case(
    case: Path, restart: Path, ramp: tuple[float, float] = BED_RAMP, t_end: float = BED_RAMP_END, frozen: bool = False
) -> Path:
    """The bed as a cfdemSolverPiso case under the inflow u = ramp[0] + ramp[1] t, from the same restart and
    DEM script as `coupled_bed`.

    The dictionaries that do not depend on the boundaries are the project's templates rendered with
    the bed's plan (an IM preset's CfdPlan with the bed's box, grains, fluid and steps: the same force
    models, interpolation false, divided voidfraction, model A); the box's patches are written here:
    inflow through the bottom (U uniformFixedValue on the ramp, voidfraction 1 on the face, so that
    the face flux is the superficial inflow as in the built-in's Boundaries.bed_inflow; p
    fixedFluxPressure), outlet at the top (p = 0, zeroGradient U), periodic x and z. Returns CFD/.
    """
    mesh = BED_MESH
    n_cfd = round(t_end / (BED_DT * BED_INTERVAL))
    plan = dataclasses.replace(
        cfd_plan(presets.preset("inertial", "M", 10)),
        scene_name="ErgunTestMPI-box",
        L=mesh.nx * mesh.h,
        H=mesh.ny * mesh.h,
        W=mesh.nz * mesh.h,
        nx=mesh.nx,
        ny=mesh.ny,
        nz=mesh.nz,
        n_cells=mesh.n_cells,
        cell_size=mesh.h,
        wall_patches=("inlet", "outlet"),
        cyclic_patches=("left", "right", "front", "back"),
        dem_dt=BED_DT,
        coupling_interval=BED_INTERVAL,
        dt=BED_DT * BED_INTERVAL,
        n_cfd_steps=n_cfd,
        n_dem_steps=n_cfd * BED_INTERVAL,
        end_time=n_cfd * BED_DT * BED_INTERVAL,
        write_every_cfd_steps=2,
        rho_f=BED_RHO_F,
        mu_f=BED_NU * BED_RHO_F,
        nu=BED_NU,
        alpha_min=0.1,  # coupled_bed's
        ddt_voidfraction="off",
    )
    assert set(plan.force_model_names) == {"DiFeliceDrag", "gradPForce", "viscForce", "Archimedes"}
    assert plan.model_type == "A" and not plan.interpolation
    boundary_free = {"system/blockMeshDict", "0/U", "0/p", "0/voidfraction"}
    files = {
        case / name.removesuffix(".j2"): render(name, template_vars(plan))
        for name in cfd_templates()
        if name.startswith("CFD/")
        and name.removeprefix("CFD/").removesuffix(".j2") not in boundary_free
        and "decomposeParDict" not in name
    }
    cfd = case / "CFD"
    L, H, W = plan.L, plan.H, plan.W
    cyclic = {
        "left": ("right", "(0 4 7 3)"),
        "right": ("left", "(1 2 6 5)"),
        "front": ("back", "(0 3 2 1)"),
        "back": ("front", "(4 5 6 7)"),
    }
    patches = "".join(
        f"    {name} {{ type cyclic; neighbourPatch {other}; faces ({faces}); }}\n"
        for name, (other, faces) in cyclic.items()
    )
    files[cfd / "system/blockMeshDict"] = (
        foam_header("blockMeshDict")
        + f"vertices ((0 0 0) ({L} 0 0) ({L} {H} 0) (0 {H} 0) (0 0 {W}) ({L} 0 {W}) ({L} {H} {W}) (0 {H} {W}));\n"
        + f"blocks (hex (0 1 2 3 4 5 6 7) ({mesh.nx} {mesh.ny} {mesh.nz}) simpleGrading (1 1 1));\n"
        + "boundary\n(\n    inlet { type patch; faces ((1 5 4 0)); }\n    outlet { type patch; faces ((3 7 6 2)); }\n"
        + patches
        + ");\n"
    )
    u0, slope = ramp
    table = f"table ((0 (0 {u0} 0)) (1 (0 {u0 + slope} 0)))"
    files[cfd / "0/U"] = _bed_boundary_field(
        "U",
        "volVectorField",
        "[0 1 -1 0 0 0 0]",
        "(0 0 0)",
        f"type uniformFixedValue; uniformValue {table};",
        "type zeroGradient;",
    )
    files[cfd / "0/p"] = _bed_boundary_field(
        "p",
        "volScalarField",
        "[0 2 -2 0 0 0 0]",
        "0",
        "type fixedFluxPressure; value uniform 0;",
        "type fixedValue; value uniform 0;",
    )
    files[cfd / "0/voidfraction"] = _bed_boundary_field(
        "voidfraction",
        "volScalarField",
        "[0 0 0 0 0 0 0]",
        "1",
        "type fixedValue; value uniform 1;",
        "type zeroGradient;",
    )
    files[case / "DEM/in.liggghts_run"] = bed_run_script(restart, frozen) + "run 0\n"  # sets up the coupling fixes
    write_files(files)
    (case / paths.RESTART_DIR).mkdir(parents=True)
    return cfd


def _as_box(values: np.ndarray) -> np.ndarray:
    """Cell values in OpenFOAM's order (x fastest, then y, then z) as the built-in's (nx, ny, nz[, 3]) arrays."""
    mesh = BED_MESH
    return np.swapaxes(values.reshape((mesh.nz, mesh.ny, mesh.nx) + values.shape[1:]), 0, 2)


def cfdem_bed(
    case: Path,
    restart: Path,
    solver,
    ramp: tuple[float, float] = BED_RAMP,
    t_end: float = BED_RAMP_END,
    frozen: bool = False,
) -> list[BedState]:
    """Run the bed on cfdemSolverPiso (serial, see cfdem_bed_case); its BedStates at the CFD writes."""

    cfd = cfdem_bed_case(case, restart, ramp, t_end, frozen)
    foam(cfd, "blockMesh")
    env = {**foam_env(), **solver.env(), "PWD": str(cfd)}
    result = subprocess.run(
        [str(solver.executable)], cwd=cfd, env=env, capture_output=True, text=True, timeout=900, check=False
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-2000:]
    out = []
    for time in foam_times(cfd, "p"):
        if time.time > 0:
            p, eps, ksl, u = (_as_box(read_field(cfd, name, time)) for name in ("p", "voidfraction", "Ksl", "U"))
            out.append(bed_state(time.time, ramp[0] + ramp[1] * time.time, p, eps, ksl, u[..., 1]))
    return out


def bed_voidage(x: np.ndarray) -> tuple[float, float]:
    """Bed height (top grain edge, 99th percentile) and mean voidage of the bed."""
    height = np.percentile(x[:, 1], 99) + BED_D / 2
    area = BED_MESH.nx * BED_MESH.nz * BED_MESH.h**2
    return height, 1 - len(x) * math.pi / 6 * BED_D**3 / (area * height)


def ergun(u: float, eps: float, height: float) -> float:
    """Ergun pressure drop (Pa) across a bed of height L: L [150 (1-e)^2/e^3 mu U/d^2 + 1.75 (1-e)/e^3 rho U^2/d]."""
    mu = BED_NU * BED_RHO_F
    return height * (
        150 * (1 - eps) ** 2 / eps**3 * mu * u / BED_D**2 + 1.75 * (1 - eps) / eps**3 * BED_RHO_F * u**2 / BED_D
    )


PACKED_U = 0.005  # m/s superficial: Re_p = rho U d / mu = 0.03
PACKED_T = 0.05  # s: the frozen bed's flow is steady long before


@pytest.fixture(scope="module")
def packed_bed(bed: Path) -> BedState:
    """The frozen bed under model A on the built-in coupler, at PACKED_T."""
    return list(coupled_bed(bed, lambda t: PACKED_U, t_end=PACKED_T, frozen=True))[-1]


@pytest.fixture(scope="module")
def packed_bed_drop(packed_bed: BedState) -> dict[str, float]:
    """The frozen bed's pressure drop (Pa) under model A; its voidage and height."""
    assert packed_bed.x is not None
    height, eps = bed_voidage(packed_bed.x)
    return {"dp": packed_bed.dp, "eps": eps, "height": height}


def test_packed_bed_pressure_drop_is_ergun(packed_bed_drop: dict[str, float]) -> None:
    assert BED_RHO_F * PACKED_U * BED_D / (BED_NU * BED_RHO_F) < 1
    eps, height = packed_bed_drop["eps"], packed_bed_drop["height"]
    assert 0.38 < eps < 0.5
    assert packed_bed_drop["dp"] == pytest.approx(ergun(PACKED_U, eps, height), rel=0.15)


def test_packed_bed_pressure_drop_is_the_same_under_model_b(bed: Path, packed_bed_drop: dict[str, float]) -> None:
    """Zhou et al. 2010: sets I and II agree in uniform flow. Model A: eps grad p = -K_sl U / rho with
    DiFeliceDrag's K; model B: grad p = -K_sl U / rho with K / eps: the same drop, not eps (~0.45)
    times it. Exactly so where eps is uniform; in the bed's surface layer the faces interpolate K / eps
    and eps^2 differently (measured: B 2.8% above A)."""
    history = list(coupled_bed(bed, lambda t: PACKED_U, t_end=PACKED_T, frozen=True, model_type="B"))
    assert history[-1][2] == pytest.approx(packed_bed_drop["dp"], rel=0.05)


@pytest.fixture(scope="module")
def ramped_bed(bed: Path) -> list[tuple[float, float, float, np.ndarray]]:
    """The free bed under the ramped inflow on the built-in coupler: (t, u, bed pressure drop, positions)."""
    return list(coupled_bed(bed, ramped_inflow, t_end=BED_RAMP_END, frozen=False))


class Fluidisation(NamedTuple):
    """A bed's buoyant weight per area (Pa), Ergun's viscous-limit U_mf and the U_mf of the model's own drag
    law (Di Felice: the bed drop n K(U/eps) U/eps^2 L equal to the weight), both in m/s."""

    weight: float
    u_mf: float
    u_mf_difelice: float


def fluidisation(x: np.ndarray) -> Fluidisation:
    """The fluidisation point of the bed of grains at positions x (bed_voidage's height and voidage)."""
    mu = BED_NU * BED_RHO_F
    height, eps = bed_voidage(x)
    area = BED_MESH.nx * BED_MESH.nz * BED_MESH.h**2
    weight = len(x) * math.pi / 6 * BED_D**3 * (BED_RHO_P - BED_RHO_F) * G / area
    u_mf = BED_D**2 * (BED_RHO_P - BED_RHO_F) * G / (150 * mu) * eps**3 / (1 - eps)
    n = len(x) / (area * height)

    def difelice_drop(u_s: float) -> float:
        k = models.difelice_coefficient(
            np.array([BED_D]), np.array([eps]), np.array([[0, u_s / eps, 0]]), BED_RHO_F, BED_NU
        )[0]
        return n * k * u_s / eps**2 * height - weight

    return Fluidisation(weight, u_mf, brentq(difelice_drop, 1e-5, 1.0))


def onset(states: list[BedState], weight: float) -> float:
    """The inflow (m/s) at which the bed's pressure drop first reaches 95% of its weight."""
    return next(s.u for s in states if s.dp > 0.95 * weight)


def test_free_bed_fluidises_near_minimum_fluidisation(ramped_bed: list[BedState]) -> None:
    bed = fluidisation(ramped_bed[0].x)
    u = np.array([s.u for s in ramped_bed])
    dp = np.array([s.dp for s in ramped_bed])
    # Below U_mf the bed is a packed bed (Delta p rising with U), above it the drop levels at the bed weight.
    packed = (u > 0.4 * bed.u_mf) & (u < 0.7 * bed.u_mf)
    fluidised = u > 1.5 * bed.u_mf
    assert np.all(dp[packed] < 0.85 * bed.weight)
    assert np.median(dp[fluidised]) == pytest.approx(bed.weight, rel=0.1)
    # The onset lies near the U_mf of Di Felice's law; Di Felice drags less than Ergun at packed voidage
    # (the packed-bed test: ~0.8 x Ergun), so its U_mf lies above Ergun's.
    assert bed.u_mf < bed.u_mf_difelice < 1.5 * bed.u_mf
    assert onset(ramped_bed, bed.weight) == pytest.approx(bed.u_mf_difelice, rel=0.1)


# --- the same beds on cfdemSolverPiso -------------------------------------------------------------------
SOLVER = find_solver()
needs_cfdem = pytest.mark.skipif(SOLVER is None, reason="cfdemSolverPiso is not built here (`make cfdem`)")


@pytest.fixture(scope="module")
def cfdem_packed_bed(bed: Path, tmp_path_factory: pytest.TempPathFactory) -> BedState:
    """The frozen bed of `packed_bed` on cfdemSolverPiso, at PACKED_T."""
    case = tmp_path_factory.mktemp("cfdem_packed_bed")
    return cfdem_bed(case, bed / "bed.restart", SOLVER, ramp=(PACKED_U, 0.0), t_end=PACKED_T, frozen=True)[-1]


@pytest.fixture(scope="module")
def cfdem_ramped_bed(bed: Path, tmp_path_factory: pytest.TempPathFactory) -> list[BedState]:
    """The free bed of `ramped_bed` on cfdemSolverPiso."""
    return cfdem_bed(tmp_path_factory.mktemp("cfdem_ramped_bed"), bed / "bed.restart", SOLVER)


@needs_cfdem
def test_packed_bed_on_cfdem_drags_less_where_the_voidfraction_jumps(
    packed_bed: BedState, cfdem_packed_bed: BedState
) -> None:
    """The same grains give both engines the same eps and Ksl; the continuum through those rows drops
    continuum_drop. cfdemSolverPiso's collocated cells then hold a fluid velocity that is not the flux's:
    next to the jumps of eps and Ksl (the bed's surface, its inlet layer) the cell's U, which the grains'
    drag reads, falls to ~0.6 of u / eps, and the clear fluid above the bed carries a checkerboard in U
    (measured: 2.3 and 0.3 of u). The built-in's staggered faces carry the flux itself; its cell value, the
    mean of two faces, is 0.91 of u / eps in the surface row. Measured drops: built-in -4.7%, cfdem -14%
    against the continuum, built-in / cfdem 1.108."""
    builtin, cfdem = packed_bed, cfdem_packed_bed
    rows = cfdem.eps < 0.5  # the packed rows, the bed's surface layer (eps ~0.57) above them
    assert np.allclose(builtin.eps, cfdem.eps, atol=0.003)
    assert np.allclose(builtin.ksl[rows], cfdem.ksl[rows], rtol=0.03)
    reference = continuum_drop(cfdem)
    assert builtin.dp == pytest.approx(reference, rel=0.07)
    assert cfdem.dp == pytest.approx(reference, rel=0.2)
    assert 1.05 < builtin.dp / cfdem.dp < 1.15
    surface = np.flatnonzero(rows)[-1]  # the top packed row
    interior = np.arange(1, surface)
    clear = cfdem.eps > 0.99
    assert np.abs(builtin.u_ratio[interior] - 1).max() < 0.03
    assert cfdem.u_ratio[surface] < 0.8 < 0.85 < builtin.u_ratio[surface]
    assert np.abs(cfdem.u_ratio[clear] - 1).max() > 0.5 > 0.15 > np.abs(builtin.u_ratio[clear] - 1).max()


@needs_cfdem
def test_ramped_bed_fluidises_on_cfdem_later_by_its_lower_drag(
    ramped_bed: list[BedState], cfdem_ramped_bed: list[BedState]
) -> None:
    """ErgunTestMPI's grains, fluid and inflow ramp on both engines from the same bed: below U_mf the drop
    rises with u, the built-in's ~10% above cfdem's (the packed-bed test's cause), past it both carry the
    bed's weight, and cfdem fluidises later, by about as much (measured onsets 0.0125 and 0.0137 m/s)."""
    bed = fluidisation(ramped_bed[0].x)
    u_c = np.array([s.u for s in cfdem_ramped_bed])
    dp_c = np.array([s.dp for s in cfdem_ramped_bed])
    dp_b = np.interp(u_c, [s.u for s in ramped_bed], [s.dp for s in ramped_bed])
    packed = (u_c > 0.3 * bed.u_mf) & (u_c < 0.8 * bed.u_mf)
    assert packed.sum() > 10
    assert np.all((dp_b[packed] / dp_c[packed] > 1.05) & (dp_b[packed] / dp_c[packed] < 1.15))
    fluidised = u_c > 1.5 * bed.u_mf
    assert np.median(dp_c[fluidised]) == pytest.approx(bed.weight, rel=0.1)
    onset_b, onset_c = onset(ramped_bed, bed.weight), onset(cfdem_ramped_bed, bed.weight)
    assert 1.03 < onset_c / onset_b < 1.2
