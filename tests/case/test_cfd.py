"""CFD case rendering for cfdemSolverPiso, checked with the real OpenFOAM v1912 tools.

Every rendered dictionary is parsed by foamDictionary, the mesh is built by
blockMesh and checked by checkMesh, the decomposition by decomposePar. What
cfdemSolverPiso itself reads (it cannot be installed here) is encoded as data
below, as read in the CFDEMcoupling-PUBLIC 3.8 sources named in each comment
(cfdemCloud.C, the sub-models under src/lagrangian/cfdemParticle/subModels/,
applications/solvers/cfdemSolverPiso/) and its tutorials settlingTestMPI and
ErgunTestMPI.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
from pathlib import Path
from typing import NamedTuple

import pytest

from cfdem_collapse.case import cfd as cfd_case
from cfdem_collapse.case.cfd import cfd_plan, render_cfd
from cfdem_collapse.case.render import render_case
from cfdem_collapse.errors import CaseExistsError, SceneError
from cfdem_collapse.run.solver_env import foam_env
from cfdem_collapse.scene import presets
from cfdem_collapse.scene.definition import Fluid, Scene
from cfdem_collapse.scene.physics import select_physics
from tests.conftest import foam

RESOLUTION = 10
#: (regime, size, fluid.model_type): every fluid preset as it ships (model A), and IM under model B
FLUID_PRESETS = [(regime, size, "A") for regime in ("inertial", "viscous") for size in ("L", "M", "S")]
FLUID_PRESETS.append(("inertial", "M", "B"))

# --- what cfdemSolverPiso reads (data, from the CFDEMcoupling sources) ----------

#: Top-level couplingProperties keys read with lookup() (cfdemCloud.C).
MANDATORY_TOP_LEVEL = (
    "modelType",
    "couplingInterval",
    "voidFractionModel",
    "locateModel",
    "meshMotionModel",
    "IOModel",
    "probeModel",
    "dataExchangeModel",
    "averagingModel",
    "clockModel",
    "smoothingModel",
    "forceModels",
    "momCoupleModels",
    "turbulenceModelType",
)
#: Allowed words of the selector keys (the models' New*.C selectors; cfdemCloud.C for modelType).
ALLOWED_VALUES = {
    "modelType": {"A", "B", "Bfull", "none"},
    "voidFractionModel": {"divided", "centre", "bigParticle", "Gauss", "IB", "trilinear", "noVoidFraction"},
    "locateModel": {"engine", "engineIB", "standard"},
    "meshMotionModel": {"noMeshMotion"},
    "IOModel": {"basicIO", "sophIO", "trackIO", "off"},
    "probeModel": {"off", "particleProbe"},
    "dataExchangeModel": {"twoWayMPI", "twoWayFiles", "oneWayVTK", "noDataExchange"},
    "averagingModel": {"dense", "dilute"},
    "clockModel": {"off", "standardClock"},
    "smoothingModel": {"off", "constDiffSmoothing"},
    "turbulenceModelType": {"turbulenceProperties"},  # OpenFOAM >= 3 (cfdemCloud.C looks the model up by this name)
    "useDDTvoidfraction": {"a", "b", "off"},  # optional; anything else is fatal (cfdemCloud.C)
}
#: Model (a selected value or a force/momCouple model) -> (Props sub-dictionary that
#: must exist, keys it must hold). Facts 2.1 "Sub-dictionaries that must exist" and
#: 2.2; Props of dense, basicIO, off and noMeshMotion are not needed. The
#: virtualMassForce entry is from virtualMassForce.C (phiFieldName is lookup()).
REQUIRED_PROPS: dict[str, tuple[str, tuple[str, ...]]] = {
    "twoWayMPI": ("twoWayMPIProps", ("liggghtsPath",)),
    "engine": ("engineProps", ()),
    "divided": ("dividedProps", ()),
    "centre": ("centreProps", ()),
    "implicitCouple": ("implicitCoupleProps", ()),
    "DiFeliceDrag": ("DiFeliceDragProps", ()),
    "KochHillDrag": ("KochHillDragProps", ()),
    "gradPForce": ("gradPForceProps", ()),
    "viscForce": ("viscForceProps", ()),
    "Archimedes": ("ArchimedesProps", ()),
    "virtualMassForce": ("virtualMassForceProps", ("phiFieldName",)),
}
#: Keys that are FatalError wherever they appear in a force model's Props (forceSubModel.C).
FATAL_FORCE_KEYS = ("treatExplicit", "treatDEM", "implDEM", "forceSubModel")
#: Keys that are FatalError in dividedProps (dividedVoidFraction.C).
FATAL_DIVIDED_KEYS = ("scaleUpVol", "weight")
#: Drag models whose implForceDEM decides the DEM force fix (DiFeliceDrag.C, KochHillDrag.C: implForceDEM).
DRAG_MODELS = ("DiFeliceDrag", "KochHillDrag")
#: liggghtsCommands: the model list is mandatory; each optional Props dict has one
#: mandatory key when present (writeLiggghts.C).
LIGGGHTS_COMMAND_PROPS = {"runLiggghts": "preNo", "writeLiggghts": "overwrite"}
#: Fields cfdemSolverPiso reads as MUST_READ from CFD/0 (cfdemSolverPiso/createFields.H), with their dimensions.
FIELDS = {
    "U": "[0 1 -1 0 0 0 0]",
    "p": "[0 2 -2 0 0 0 0]",
    "voidfraction": "[0 0 0 0 0 0 0]",
    "Us": "[0 1 -1 0 0 0 0]",
    "Ksl": "[1 -3 -1 0 0 0 0]",
    "rho": "[1 -3 0 0 0 0 0]",
}
WALLS = ("left", "right", "bottom", "top")
CYCLICS = ("front", "back")


# --- helpers ------------------------------------------------------------------


def value(case: Path, file: str, entry: str) -> str:
    """foamDictionary's value of `entry` (a/b for sub-dictionaries), at full precision."""
    return foam(case, "foamDictionary", "-precision", "17", "-entry", entry, "-value", file).strip()


def keywords(case: Path, file: str, entry: str | None = None) -> list[str]:
    scope = [] if entry is None else ["-entry", entry]
    return foam(case, "foamDictionary", *scope, "-keywords", file).split()


def words(text: str) -> list[str]:
    """The words of an OpenFOAM list value '( a b c )'."""
    return text.strip().strip("()").split()


def unquote(text: str) -> str:
    return text.strip().strip('"')


def dimensions(text: str) -> tuple[int, ...]:
    """The dimension set '[0 2 -1 0 0 0 0]' at the start of a value, as integers."""
    match = re.match(r"\s*\[([^\]]*)\]", text)
    assert match, text
    return tuple(int(x) for x in match.group(1).split())


def vector(text: str) -> tuple[float, ...]:
    return tuple(float(x) for x in words(text))


class RenderedCase(NamedTuple):
    """A rendered, meshed case: its scene, its folder and the files rendered."""

    scene: Scene
    folder: Path
    files: list[Path]


@pytest.fixture(scope="module", params=FLUID_PRESETS, ids=lambda p: f"{p[0]}-{p[1]}-{p[2]}")
def case(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> RenderedCase:
    """A rendered and meshed case of one fluid preset: (scene, case_dir, rendered paths)."""
    regime, size, model_type = request.param
    scene = presets.preset(regime, size, RESOLUTION).replace(fluid={"model_type": model_type})
    case_dir = tmp_path_factory.mktemp(f"{regime}-{size}-{model_type}")
    paths = render_cfd(scene, case_dir)
    foam(case_dir / "CFD", "blockMesh")
    return RenderedCase(scene, case_dir, paths)


# --- every dictionary is valid OpenFOAM -----------------------------------------


@pytest.mark.solver
def test_every_rendered_dictionary_parses(case: RenderedCase) -> None:
    case_dir, paths = case.folder, case.files
    cfd = case_dir / "CFD"
    dictionaries = [p for p in paths if cfd in p.parents]
    expected = {f"0/{f}" for f in FIELDS} | {
        "system/blockMeshDict",
        "system/controlDict",
        "system/fvSchemes",
        "system/fvSolution",
        "system/decomposeParDict",
        "constant/couplingProperties",
        "constant/liggghtsCommands",
        "constant/transportProperties",
        "constant/g",
        "constant/turbulenceProperties",
    }
    assert {str(p.relative_to(cfd)) for p in dictionaries} == expected
    for path in dictionaries:
        out = foam(cfd, "foamDictionary", str(path.relative_to(cfd)))
        # the header object name is the file name, as OpenFOAM's IOobject requires
        assert re.search(rf"object\s+{re.escape(path.name)};", out), path


@pytest.mark.solver
def test_scripts_are_executable_bash(case: RenderedCase) -> None:
    case_dir, paths = case.folder, case.files
    for name in ("Allrun", "Allrun.parallel"):
        script = case_dir / name
        assert script in paths and os.access(script, os.X_OK)
        assert subprocess.run(["bash", "-n", str(script)], check=False).returncode == 0
        text = script.read_text()
        assert "set -euo pipefail" in text
        for forbidden in ("cleanCFDEMcase", "rm ", "-force", "read "):
            assert forbidden not in text, f"{name} contains {forbidden!r}"
    parallel = (case_dir / "Allrun.parallel").read_text()
    n = case.scene.numerics.n_procs
    steps = [
        "(cd CFD && blockMesh)",
        "in.liggghts_init",
        "(cd CFD && decomposePar)",
        "cfdemSolverPiso -parallel",
        "(cd CFD && reconstructPar",
    ]
    assert f"MPIRUN=(mpirun -np {n})" in parallel
    positions = [parallel.index(step) for step in steps]
    assert positions == sorted(positions), "Allrun.parallel runs its steps out of order"


# --- time stepping ----------------------------------------------------------------


@pytest.mark.solver
def test_control_dict_time_stepping(case: RenderedCase) -> None:
    scene, case_dir = case.scene, case.folder
    cfd = case_dir / "CFD"
    n = scene.numerics.coupling_interval
    delta_t = float(value(cfd, "system/controlDict", "deltaT"))
    # Δt_CFD = couplingInterval Δt_DEM exactly (dataExchangeModel.C checkTSsize: otherwise FatalError or sub-stepping)
    assert delta_t == n * scene.dt
    assert int(value(cfd, "constant/couplingProperties", "couplingInterval")) == n
    assert value(cfd, "system/controlDict", "application") == "cfdemSolverPiso"
    assert value(cfd, "system/controlDict", "adjustTimeStep") == "no"  # level0_Solver.H
    # a whole number of CFD steps, covering the scene's end time by less than one frame
    end_time = float(value(cfd, "system/controlDict", "endTime"))
    steps = end_time / delta_t
    assert abs(steps - round(steps)) < 1e-6
    assert value(cfd, "system/controlDict", "writeControl") == "timeStep"
    write_steps = int(value(cfd, "system/controlDict", "writeInterval"))
    assert round(steps) % write_steps == 0  # the final state is written
    frame = write_steps * delta_t
    assert scene.end_time <= end_time + 1e-12 < scene.end_time + frame
    # frames as close as CFD steps allow to the scene's output_every DEM steps
    assert abs(write_steps * n - scene.output_every) <= n / 2
    ctx = cfd_plan(scene)
    assert ctx.write_every_dem_steps == write_steps * n and ctx.n_dem_steps == round(steps) * n


# --- couplingProperties -------------------------------------------------------------


@pytest.mark.solver
def test_coupling_properties_mandatory_keywords(case: RenderedCase) -> None:
    scene, case_dir = case.scene, case.folder
    cfd, file = case_dir / "CFD", "constant/couplingProperties"
    top = keywords(cfd, file)
    missing = [k for k in MANDATORY_TOP_LEVEL if k not in top]
    assert not missing, f"mandatory keys missing: {missing}"
    for key, allowed in ALLOWED_VALUES.items():
        assert value(cfd, file, key) in allowed, key
    force_models = words(value(cfd, file, "forceModels"))
    mom_couple = words(value(cfd, file, "momCoupleModels"))
    assert "explicitCouple" not in mom_couple and "implicitCouple" in mom_couple  # cfdTools/checkImCoupleM.H
    selected = [value(cfd, file, k) for k in ("voidFractionModel", "locateModel", "dataExchangeModel")]
    for model in selected + force_models + mom_couple:
        assert model in REQUIRED_PROPS, f"no mandatory-key data for {model}"
        props, required = REQUIRED_PROPS[model]
        assert props in top, f"{props} missing for {model}"
        present = keywords(cfd, file, props)
        assert all(k in present for k in required), f"{props} lacks {set(required) - set(present)}"
        if model in force_models:
            assert not set(FATAL_FORCE_KEYS) & set(present), f"{props} uses an obsolete (fatal) key"
    assert not set(FATAL_DIVIDED_KEYS) & set(keywords(cfd, file, "dividedProps"))
    # the forces take the fluid of the grain's centre cell, as the built-in coupler does (cfd.FORCE_INTERPOLATION)
    for model in ("DiFeliceDrag", "gradPForce", "viscForce"):
        if model in force_models:
            assert value(cfd, file, f"{model}Props/interpolation") == "false", model
    # the DEM script path, relative to CFD/, points at the case's DEM/in.liggghts_run
    liggghts = unquote(value(cfd, file, "twoWayMPIProps/liggghtsPath"))
    assert (cfd / liggghts).resolve() == (case_dir / "DEM" / "in.liggghts_run").resolve()
    # every model of physics.select_physics is there, each with its reason as a comment
    text = (cfd / file).read_text()
    for model in cfd_case.force_models(scene):
        assert model.name in force_models
        assert re.search(rf"^\s*{model.name}\s*// .*{re.escape(model.reason[:30])}", text, re.M), model.name


@pytest.mark.solver
def test_coupling_pairing_rules(case: RenderedCase) -> None:
    scene, case_dir = case.scene, case.folder
    cfd, file = case_dir / "CFD", "constant/couplingProperties"
    ctx = cfd_plan(scene)
    model_type = value(cfd, file, "modelType").strip('"')
    force_models = words(value(cfd, file, "forceModels"))
    # level0_Solver.H: A needs gradPForce and viscForce, B forbids them; Bfull cannot run in cfdemSolverPiso
    assert model_type in {"A", "B"}
    has_gradp_visc = {"gradPForce", "viscForce"} <= set(force_models)
    assert has_gradp_visc if model_type == "A" else not ({"gradPForce", "viscForce"} & set(force_models))
    # p excludes the hydrostatic part (no gravity in the fluid, cfdemSolverPiso.C): buoyancy needs Archimedes
    assert "Archimedes" in force_models
    assert vector(value(cfd, "constant/g", "value")) == (0.0, -9.81, 0.0)
    # exactly one drag model, implicit on the CFD side (explicit is fatal: forceSubModel.C, no explicitCouple)
    drags = [m for m in force_models if m in DRAG_MODELS]
    assert len(drags) == 1
    props = f"{drags[0]}Props"
    assert value(cfd, file, f"{props}/treatForceExplicit") in {"false", "off", "no"}
    # implForceDEM true <=> the DEM must use couple/cfd/force/implicit (fix_cfd_coupling_force_implicit.cpp)
    impl = value(cfd, file, f"{props}/implForceDEM") in {"true", "on", "yes"}
    assert impl == ctx.implicit_force
    assert ctx.dem_force_fix.split()[0] == ("couple/cfd/force/implicit" if impl else "couple/cfd/force")
    if not impl:  # a frozen drag force is only stable for T_c << tau_p (checkCouplingInterval.C)
        assert ctx.coupling_to_response_time <= ctx.max_coupling_to_response_time
    # divided alphaMin: accepted range [0.01, 1] (dividedVoidFraction.C) and below the voidfraction of a
    # random close packing (1 - 0.64), so it never clips a real packing
    alpha_min = float(value(cfd, file, "dividedProps/alphaMin"))
    assert 0.01 <= alpha_min <= 1.0 and alpha_min < 1.0 - 0.64
    # cells hold several particle volumes (checkCouplingInterval.C)
    assert ctx.cell_to_particle_volume >= ctx.min_cell_to_particle_volume


@pytest.mark.solver
def test_liggghts_commands(case: RenderedCase) -> None:
    case_dir = case.folder
    cfd, file = case_dir / "CFD", "constant/liggghtsCommands"
    present = keywords(cfd, file)
    models = words(value(cfd, file, "liggghtsCommandModels"))
    assert "runLiggghts" in models  # without it the DEM never advances
    for model, key in LIGGGHTS_COMMAND_PROPS.items():
        if f"{model}Props" in present:
            assert key in keywords(cfd, file, f"{model}Props")
    if "writeLiggghtsProps" in present:
        assert "writeLast" not in keywords(cfd, file, "writeLiggghtsProps")  # fatal old key
        # the restart directory must exist when the solver writes: Allrun creates it
        path = unquote(value(cfd, file, "writeLiggghtsProps/path"))
        assert f"mkdir -p logs {Path(path).relative_to('..')}" in (case_dir / "Allrun.parallel").read_text()


@pytest.mark.solver
def test_fluid_properties(case: RenderedCase) -> None:
    scene, case_dir = case.scene, case.folder
    cfd = case_dir / "CFD"
    assert scene.fluid is not None
    assert value(cfd, "constant/transportProperties", "transportModel") == "Newtonian"
    nu = value(cfd, "constant/transportProperties", "nu")
    assert dimensions(nu) == (0, 2, -1, 0, 0, 0, 0)
    assert float(nu.split()[-1]) == pytest.approx(scene.fluid.mu_f / scene.fluid.rho_f, rel=1e-14)
    assert value(cfd, "constant/turbulenceProperties", "simulationType") == "laminar"
    assert float(value(cfd, "0/rho", "internalField").split()[-1]) == scene.fluid.rho_f
    # a fluid at rest with no particles yet
    assert value(cfd, "0/voidfraction", "internalField") == "uniform 1"
    u = value(cfd, "0/U", "internalField")
    assert u.split()[0] == "uniform" and vector(u.removeprefix("uniform")) == (0.0, 0.0, 0.0)


@pytest.mark.solver
def test_schemes_and_solution(case: RenderedCase) -> None:
    case_dir = case.folder
    cfd = case_dir / "CFD"
    # fluxRequired p is mandatory: the solver never calls setFluxRequired (cfdemSolverPiso.C)
    assert "p" in keywords(cfd, "system/fvSchemes", "fluxRequired")
    solvers = keywords(cfd, "system/fvSolution", "solvers")
    assert {"p", "pFinal", "U"} <= set(solvers)
    piso = keywords(cfd, "system/fvSolution", "PISO")
    assert {"nCorrectors", "nNonOrthogonalCorrectors", "pRefCell", "pRefValue"} <= set(piso)
    assert int(value(cfd, "system/fvSolution", "PISO/nCorrectors")) >= 2


# --- mesh and boundary conditions ------------------------------------------------------


@pytest.mark.solver
def test_mesh_is_the_scene_box(case: RenderedCase) -> None:
    scene, case_dir = case.scene, case.folder
    cfd = case_dir / "CFD"
    ctx = cfd_plan(scene)
    nx, ny, nz = ctx.nx, ctx.ny, ctx.nz
    d = scene.domain
    assert (nx, ny, nz) == tuple(round(x / scene.numerics.cell_size) for x in (d.L, d.H, d.W))
    out = foam(cfd, "checkMesh")
    assert "Mesh OK." in out
    assert int(re.search(r"^\s*cells:\s+(\d+)", out, re.M).group(1)) == nx * ny * nz
    box = re.search(r"Overall domain bounding box \(([^)]*)\) \(([^)]*)\)", out)
    assert vector(box.group(1)) == pytest.approx((0, 0, 0), abs=1e-15)
    assert vector(box.group(2)) == pytest.approx(scene.size, rel=1e-12)
    faces = {m.group(1): int(m.group(2)) for m in re.finditer(r"^\s+(\w+)\s+(\d+)\s+\d+\s+ok", out, re.M)}
    assert faces == {
        "left": ny * nz,
        "right": ny * nz,
        "bottom": nx * nz,
        "top": nx * nz,
        "front": nx * ny,
        "back": nx * ny,
    }
    boundary = (cfd / "constant/polyMesh/boundary").read_text()
    for patch in WALLS:
        assert re.search(rf"{patch}\s*\{{\s*type\s+wall;", boundary), patch
    for patch, partner in (("front", "back"), ("back", "front")):
        block = re.search(rf"\n\s*{patch}\s*\{{([^}}]*)\}}", boundary).group(1)
        assert re.search(r"type\s+cyclic;", block) and re.search(rf"neighbourPatch\s+{partner};", block)


@pytest.mark.solver
def test_fields_have_consistent_boundary_conditions(case: RenderedCase) -> None:
    case_dir = case.folder
    cfd = case_dir / "CFD"
    for field, dims in FIELDS.items():
        path = f"0/{field}"
        assert dimensions(value(cfd, path, "dimensions")) == dimensions(dims), field
        assert set(keywords(cfd, path, "boundaryField")) == set(WALLS + CYCLICS), field
        for patch in CYCLICS:
            assert value(cfd, path, f"boundaryField/{patch}/type") == "cyclic"
        for patch in WALLS:
            kind = value(cfd, path, f"boundaryField/{patch}/type")
            expected = {"U": {"noSlip"}, "p": {"fixedFluxPressure", "zeroGradient"}}.get(field, {"zeroGradient"})
            assert kind in expected, f"{field} on {patch}: {kind}"


# --- parallel decomposition ---------------------------------------------------------


@pytest.mark.solver
@pytest.mark.parametrize("n_procs", [1, 2, 4])
def test_decomposition_matches_processor_grid(tmp_path: Path, n_procs: int) -> None:
    scene = presets.preset("inertial", "M", RESOLUTION).replace(numerics={"n_procs": n_procs})
    render_cfd(scene, tmp_path)
    cfd = tmp_path / "CFD"
    ctx = cfd_plan(scene)
    grid = ctx.processor_grid
    assert math.prod(grid) == n_procs
    assert int(value(cfd, "system/decomposeParDict", "numberOfSubdomains")) == math.prod(grid)
    assert tuple(int(x) for x in words(value(cfd, "system/decomposeParDict", "simpleCoeffs/n"))) == grid
    assert ctx.processors == " ".join(map(str, grid))  # the LIGGGHTS processors command
    assert all(g <= c for g, c in zip(grid, (ctx.nx, ctx.ny, ctx.nz), strict=True))  # no empty subdomain
    if n_procs == 2:
        foam(cfd, "blockMesh")
        out = foam(cfd, "decomposePar")
        cells = [int(c) for c in re.findall(r"Number of cells = (\d+)", out)]
        assert len(cells) == 2 and sum(cells) == ctx.n_cells and min(cells) > 0
        assert (cfd / "processor0").is_dir() and (cfd / "processor1").is_dir()


def test_processor_grid_refuses_empty_subdomains() -> None:
    with pytest.raises(cfd_case.CfdCaseError, match="only 5 cells along x"):
        cfd_case.processor_grid(7 * 5 * 3, (5, 5, 5))
    assert cfd_case.processor_grid(2, (25, 14, 5)) == (2, 1, 1)  # splits the long x first


# --- behaviour of rendering and of the scripts --------------------------------------


def test_dry_scene_has_no_cfd(tmp_path: Path) -> None:
    scene = presets.preset("free-fall", "M")
    assert scene.fluid is None
    assert render_cfd(scene, tmp_path) == []
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(cfd_case.CfdCaseError, match="no CFD"):
        cfd_plan(scene)


def test_render_refuses_to_overwrite(tmp_path: Path) -> None:
    im = presets.preset("inertial", "M", RESOLUTION)
    first = render_cfd(im, tmp_path)
    snapshot = {p: p.read_text() for p in first}
    assert render_cfd(im, tmp_path) == first  # same scene: a no-op
    assert {p: p.read_text() for p in first} == snapshot
    vm = presets.preset("viscous", "M", RESOLUTION)  # differs in nu, times, reasons
    with pytest.raises(FileExistsError):
        render_cfd(vm, tmp_path)
    assert {p: p.read_text() for p in first} == snapshot  # nothing was touched


@pytest.mark.solver
def test_virtual_mass_scene(tmp_path: Path) -> None:
    """Light grains (added mass 0.5 rho_f / rho_p > 0.25) get virtualMassForce, with its mandatory keys."""
    scene = presets.preset("inertial", "M", RESOLUTION).replace(particles={"rho_p": 1500.0})
    ctx = cfd_plan(scene)
    assert "virtualMassForce" in ctx.force_model_names and ctx.virtual_mass
    render_cfd(scene, tmp_path)
    cfd, file = tmp_path / "CFD", "constant/couplingProperties"
    assert "virtualMassForce" in words(value(cfd, file, "forceModels"))
    present = keywords(cfd, file, "virtualMassForceProps")
    assert set(REQUIRED_PROPS["virtualMassForce"][1]) <= set(present)
    # explicit force: must go to the DEM only, or readSwitches aborts (no explicitCouple)
    assert value(cfd, file, "virtualMassForceProps/treatForceDEM") == "true"
    assert value(cfd, file, "virtualMassForceProps/splitUrelCalculation") == "true"


@pytest.mark.solver
@pytest.mark.parametrize("ddt", ["a", "b", "off"])
def test_continuity_form_reaches_cfdem_and_the_builtin_coupler(ddt: str, tmp_path: Path) -> None:
    """fluid.ddt_voidfraction: the d(alpha_f)/dt of J19 eq. C.1b, as CFDEM's useDDTvoidfraction words it."""
    scene = presets.preset("inertial", "M", RESOLUTION)
    assert scene.fluid is not None and scene.fluid.ddt_voidfraction == "off"  # cfdemSolverPiso's default
    scene = scene.replace(fluid={"ddt_voidfraction": ddt})
    render_cfd(scene, tmp_path)
    word = value(tmp_path / "CFD", "constant/couplingProperties", "useDDTvoidfraction")
    assert word == ddt == cfd_plan(scene).ddt_voidfraction  # what the built-in coupler reads


def test_case_rendered_before_a_field_existed_is_kept_and_resumes(tmp_path: Path) -> None:
    """A case whose scene.toml predates fluid.ddt_voidfraction is the same scene at the field's default."""
    scene = presets.preset("inertial", "M", RESOLUTION)
    render_case(scene, tmp_path)
    toml = tmp_path / "scene.toml"
    older = "".join(line for line in toml.read_text().splitlines(True) if not line.startswith("ddt_voidfraction"))
    assert older != toml.read_text()
    toml.write_text(older)
    coupling = tmp_path / "CFD/constant/couplingProperties"
    coupling.write_text(coupling.read_text().replace("useDDTvoidfraction", "// useDDTvoidfraction"))  # older template
    before = {p: p.read_text() for p in tmp_path.rglob("*") if p.is_file()}
    render_case(scene, tmp_path)  # accepted: nothing rewritten
    assert {p: p.read_text() for p in tmp_path.rglob("*") if p.is_file()} == before
    with pytest.raises(CaseExistsError, match="holds a different scene"):
        render_case(scene.replace(fluid={"ddt_voidfraction": "b"}), tmp_path)


@pytest.mark.solver
def test_model_type_reaches_cfdem_and_the_builtin_coupler(tmp_path: Path) -> None:
    scene = presets.preset("inertial", "M", RESOLUTION)
    assert scene.fluid is not None and scene.fluid.model_type == "A"  # J19 eqs. C.1a, C.2a
    scene = scene.replace(fluid={"model_type": "B"})
    render_cfd(scene, tmp_path)
    assert value(tmp_path / "CFD", "constant/couplingProperties", "modelType") == "B" == cfd_plan(scene).model_type
    with pytest.raises(SceneError, match=r"fluid.model_type = 'Bfull': must be one of A, B"):
        scene.replace(fluid={"model_type": "Bfull"})  # the built-in coupler runs A and B only


@pytest.mark.solver
def test_archimedes_off_leaves_the_force_model_out_of_cfdem_and_the_builtin_coupler(tmp_path: Path) -> None:
    """fluid.archimedes false: no Archimedes in couplingProperties' forceModels nor its Props, and the plan
    (which the built-in coupler reads for its buoyancy) says the grains feel none."""
    scene = presets.preset("inertial", "M", RESOLUTION)
    assert scene.fluid is not None and scene.fluid.archimedes
    assert "Archimedes" in cfd_plan(scene).force_model_names
    scene = scene.replace(fluid={"archimedes": False})
    render_cfd(scene, tmp_path)
    cfd, file = tmp_path / "CFD", "constant/couplingProperties"
    assert words(value(cfd, file, "forceModels")) == ["DiFeliceDrag", "gradPForce", "viscForce"]
    assert "ArchimedesProps" not in (cfd / file).read_text()
    assert "buoyancy (fluid.archimedes = false" in select_physics(scene).reason
    with pytest.raises(SceneError, match=r"fluid.archimedes = 'no': expected bool"):
        scene.replace(fluid={"archimedes": "no"})


def test_unknown_continuity_form_is_refused() -> None:
    with pytest.raises(SceneError, match=r"fluid.ddt_voidfraction = 'on': must be one of a, b, off"):
        presets.preset("inertial", "M", RESOLUTION).replace(fluid={"ddt_voidfraction": "on"})


@pytest.mark.solver
def test_lift_scene_warns_and_runs_without_lift(tmp_path: Path) -> None:
    """Large grains in water (Re ~ 56 > 50): lift would matter, but MeiLift cannot run in cfdemSolverPiso."""
    scene = presets.preset("inertial", "L", RESOLUTION).replace(fluid=Fluid(rho_f=1000.0, mu_f=1e-3))
    render_cfd(scene, tmp_path)
    cfd, file = tmp_path / "CFD", "constant/couplingProperties"
    assert "MeiLift" not in words(value(cfd, file, "forceModels"))
    assert "WARNING" in (cfd / file).read_text()


@pytest.mark.solver
def test_openfoam_needs_only_wm_project_dir(tmp_path: Path) -> None:
    render_cfd(presets.preset("viscous", "S", RESOLUTION), tmp_path)
    cfd = tmp_path / "CFD"
    bare = {k: v for k, v in os.environ.items() if not k.startswith(("WM_", "FOAM_"))}
    bare["PWD"] = str(cfd.resolve())
    cmd = ["foamDictionary", "-entry", "application", "-value", "system/controlDict"]
    without = subprocess.run(cmd, cwd=cfd, env=bare, capture_output=True, text=True, check=False)
    assert without.returncode != 0 and "controlDict" in without.stderr + without.stdout
    env = foam_env(bare)
    with_env = subprocess.run(cmd, cwd=cfd, env=env, capture_output=True, text=True, check=False)
    assert with_env.returncode == 0 and with_env.stdout.strip() == "cfdemSolverPiso"


@pytest.mark.solver
@pytest.mark.parametrize("n_procs", [1, 2])
def test_allrun_meshes_then_refuses_to_rerun(tmp_path: Path, n_procs: int) -> None:
    """Allrun builds the mesh in a bare environment, skips a done packing and never reruns the solver."""
    scene = presets.preset("viscous", "M", RESOLUTION).replace(numerics={"n_procs": n_procs})
    render_cfd(scene, tmp_path)
    (tmp_path / "DEM/post").mkdir(parents=True)
    (tmp_path / "DEM/post/packing.restart").write_text("stands for a finished packing run\n")
    (tmp_path / "logs").mkdir()
    (tmp_path / "logs/cfdemSolverPiso.log").write_text("stands for a previous coupled run\n")
    bare = {k: v for k, v in os.environ.items() if not k.startswith(("WM_", "FOAM_"))}
    result = subprocess.run(
        ["./Allrun"],
        cwd=tmp_path,
        env=bare,
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 1, result.stdout + result.stderr
    assert "refusing" in result.stderr
    assert (tmp_path / "CFD/constant/polyMesh/points").is_file()
    assert "Mesh OK." in (tmp_path / "logs/checkMesh.log").read_text()
    assert (tmp_path / "logs/cfdemSolverPiso.log").read_text() == "stands for a previous coupled run\n"
    assert (tmp_path / "DEM/post/packing.restart").read_text() == "stands for a finished packing run\n"
    assert (tmp_path / "DEM/post/restart").is_dir()  # writeLiggghts' path must exist
    assert not (tmp_path / "CFD/processor0").exists()  # refused before decomposing


def test_a_case_rendered_by_other_templates_keeps_its_files(tmp_path: Path) -> None:
    """A study run again after an upgrade re-renders its members: a case of the same scene keeps the files it
    was rendered with (it resumes as it started) and gets only the ones it lacks."""
    scene = presets.preset("inertial", "M", RESOLUTION)
    case = tmp_path / "case"
    render_case(scene, case)
    init = case / "DEM/in.liggghts_init"
    older = init.read_text().replace("write_restart", "# an older template\nwrite_restart", 1)
    init.write_text(older)
    (case / "CFD/system/fvSchemes").unlink()
    render_case(scene, case)
    assert init.read_text() == older
    assert (case / "CFD/system/fvSchemes").is_file()
