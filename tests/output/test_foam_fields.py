"""Fluid readers on real OpenFOAM v1912 and LIGGGHTS output, and the fluid energies of J19 eq. 25.

The OpenFOAM output comes from Debian's pimpleFoam run on particle-free
copies of a rendered preset case (its blockMeshDict, fvSchemes, transport
properties and 0/ fields). cfdemSolverPiso's controlDict and fvSolution are
not pimpleFoam's, so :func:`pimple_case` writes pimpleFoam variants of those
two (and decomposeParDict) here, in the test, and turns the top wall into a
moving lid. pimpleFoam does not know voidfraction; two function objects
(readFields + writeObjects) register the rendered 0/voidfraction and write it
at every write time, as cfdemSolverPiso does, so each time directory holds
U, p and voidfraction.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path
from time import perf_counter

import numpy as np
import pandas as pd
import pytest
from foamlib import FoamFieldFile, FoamFile

from cfdem_collapse.analysis import fluid_energy
from cfdem_collapse.analysis.report import analyze_case
from cfdem_collapse.case.paths import DUMP_DIR
from cfdem_collapse.case.render import render_case
from cfdem_collapse.output import foam_fields as fluid
from cfdem_collapse.output.dumps import read_frames
from cfdem_collapse.scene.definition import Scene
from cfdem_collapse.scene.presets import preset
from tests.conftest import foam, foam_header, free_grains, liggghts

RESOLUTION = 6  # 15 x 8 x 5 = 600 cells of 2 mm
LID = 0.05  # m/s, lid (top wall) speed of the cavity runs
#: Cavity CFD step in DEM steps of the scene, so that frame and CFD times coincide.
DEM_STEPS_PER_CFD_STEP = 1000
N_STEPS, WRITE_EVERY = 50, 10


def pimple_case(
    rendered: Path,
    dest: Path,
    *,
    write_format: str = "ascii",
    n_procs: int = 1,
    dt: float,
    n_steps: int = N_STEPS,
    write_every: int = WRITE_EVERY,
    lid: float = LID,
    periodic_x: bool = False,
    nu: float | None = None,
) -> Path:
    """A particle-free pimpleFoam copy of a rendered case, meshed and run; returns the case folder.

    periodic_x turns the left/right walls into a cyclic pair (plane Couette
    flow under the lid); nu overrides the kinematic viscosity.
    """
    cfd = dest / "CFD"
    for rel in (
        "system/blockMeshDict",
        "system/fvSchemes",
        "constant/transportProperties",
        "constant/turbulenceProperties",
        "0/U",
        "0/p",
        "0/voidfraction",
    ):
        (cfd / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(rendered / "CFD" / rel, cfd / rel)
    shutil.copy(rendered / "scene.toml", dest / "scene.toml")
    (cfd / "system/controlDict").write_text(
        foam_header("controlDict")
        + f"""
application     pimpleFoam;
startFrom       startTime;
startTime       0;
stopAt          endTime;
endTime         {n_steps * dt!r};
deltaT          {dt!r};
writeControl    timeStep;
writeInterval   {write_every};
purgeWrite      0;
writeFormat     {write_format};
writePrecision  12;
writeCompression off;
timeFormat      general;
timePrecision   12;
runTimeModifiable no;
functions
{{
    // pimpleFoam has no voidfraction: register 0/voidfraction and write it at every write time
    readVoidfraction {{ type readFields; libs ("libfieldFunctionObjects.so"); fields (voidfraction); }}
    writeVoidfraction
    {{
        type writeObjects; libs ("libutilityFunctionObjects.so");
        objects (voidfraction); writeControl writeTime; writeOption anyWrite;
    }}
}}
"""
    )
    # tight tolerances: serial and decomposed runs then agree to ~1e-12
    (cfd / "system/fvSolution").write_text(
        foam_header("fvSolution")
        + """
solvers
{
    p { solver PCG; preconditioner DIC; tolerance 1e-13; relTol 0; }
    pFinal { $p; }
    "(U|UFinal)" { solver PBiCGStab; preconditioner DILU; tolerance 1e-15; relTol 0; }
}
PIMPLE
{
    momentumPredictor yes; nOuterCorrectors 1; nCorrectors 2; nNonOrthogonalCorrectors 0;
    pRefCell 0; pRefValue 0;
}
"""
    )
    (cfd / "system/decomposeParDict").write_text(
        foam_header("decomposeParDict")
        + f"""
numberOfSubdomains {n_procs};
method simple;
simpleCoeffs {{ n ({n_procs} 1 1); delta 0.001; }}
"""
    )
    FoamFile(cfd / "0/U")["boundaryField"]["top"] = {"type": "fixedValue", "value": [lid, 0.0, 0.0]}
    if periodic_x:
        mesh = FoamFile(cfd / "system/blockMeshDict")
        boundary = []
        for name, patch in mesh["boundary"]:
            patch = dict(patch)
            if name in ("left", "right"):
                partner = "right" if name == "left" else "left"
                patch = {"type": "cyclic", "neighbourPatch": partner, "faces": patch["faces"]}
            boundary.append((name, patch))
        mesh["boundary"] = boundary
        for field in ("U", "p", "voidfraction"):
            for name in ("left", "right"):
                FoamFile(cfd / "0" / field)["boundaryField"][name] = {"type": "cyclic"}
    if nu is not None:
        dimensions = FoamFile.DimensionSet(length=2, time=-1)
        FoamFile(cfd / "constant/transportProperties")["nu"] = FoamFile.Dimensioned(nu, dimensions, "nu")
    foam(cfd, "blockMesh")
    if n_procs == 1:
        foam(cfd, "pimpleFoam")
    else:
        foam(cfd, "decomposePar")
        foam(cfd, "mpirun", "-np", str(n_procs), "pimpleFoam", "-parallel")  # no reconstructPar
    return dest


@pytest.fixture(scope="module")
def rendered(tmp_path_factory: pytest.TempPathFactory) -> Path:
    case = tmp_path_factory.mktemp("rendered") / "IM"
    render_case(preset("inertial", "M", RESOLUTION), case)
    return case


@pytest.fixture(scope="module")
def scene(rendered: Path) -> Scene:
    return Scene.load(rendered / "scene.toml")


@pytest.fixture(scope="module")
def runs(rendered: Path, scene: Scene, tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, int], Path]:
    """The lid-driven cavity, ASCII and binary, serial and decomposed on 2 ranks."""
    root = tmp_path_factory.mktemp("runs")
    dt = DEM_STEPS_PER_CFD_STEP * scene.dt
    return {
        (fmt, n): pimple_case(rendered, root / f"{fmt}{n}", write_format=fmt, n_procs=n, dt=dt)
        for fmt in ("ascii", "binary")
        for n in (1, 2)
    }


def last(case: Path) -> fluid.FoamTime:
    return fluid.foam_times(fluid.cfd_dir(case))[-1]


# --- time directories ---------------------------------------------------------


@pytest.mark.solver
def test_times_serial_and_decomposed(runs: dict[tuple[str, int], Path], scene: Scene) -> None:
    dt = DEM_STEPS_PER_CFD_STEP * scene.dt
    expected = [k * WRITE_EVERY * dt for k in range(N_STEPS // WRITE_EVERY + 1)]
    for (_fmt, n), case in runs.items():
        cfd = fluid.cfd_dir(case)
        times = fluid.foam_times(cfd)
        assert np.allclose([t.time for t in times], expected, rtol=1e-10, atol=0)
        assert [t.decomposed for t in times] == [False] + [n > 1] * (len(times) - 1)
        assert len(fluid.processor_dirs(cfd)) == (n if n > 1 else 0)
        assert fluid.has_fluid_output(case)


@pytest.mark.solver
def test_fields_and_voidfraction_of_particle_free_flow(runs: dict[tuple[str, int], Path]) -> None:
    for (fmt, n), case in runs.items():
        cfd = fluid.cfd_dir(case)
        header = FoamFieldFile((fluid.processor_dirs(cfd)[0] if n > 1 else cfd) / last(case).name / "U")["FoamFile"]
        assert header["format"] == fmt
        for time in fluid.foam_times(cfd):
            fields = fluid.read_fields(cfd, time)
            assert fields["U"].shape == (600, 3) and fields["p"].shape == (600,)
            assert np.array_equal(fields["voidfraction"], np.ones(600))  # no particles: alpha_f = 1
            assert np.isfinite(fields["U"]).all()
        u = fluid.read_field(cfd, "U", last(case))
        assert 0 < np.abs(u).max() < LID  # the lid drives the flow; no cell outruns it


@pytest.mark.solver
def test_binary_and_ascii_agree(runs: dict[tuple[str, int], Path], tmp_path: Path) -> None:
    """Independent runs agree to the ASCII rounding (12 digits); the same data converted is identical."""
    ascii_case, binary_case = runs["ascii", 1], runs["binary", 1]
    a = fluid.read_fields(fluid.cfd_dir(ascii_case), last(ascii_case))
    b = fluid.read_fields(fluid.cfd_dir(binary_case), last(binary_case))
    for name in a:
        assert np.allclose(a[name], b[name], rtol=0, atol=1e-9 * max(np.abs(a[name]).max(), 1e-30)), name
    # foamFormatConvert rewrites the ASCII run's fields in binary: bit-identical values expected
    copy = tmp_path / "converted"
    shutil.copytree(ascii_case, copy)
    cfd = copy / "CFD"
    foam(cfd, "foamDictionary", "system/controlDict", "-entry", "writeFormat", "-set", "binary")
    foam(cfd, "foamFormatConvert", "-time", last(copy).name)
    assert FoamFieldFile(cfd / last(copy).name / "U")["FoamFile"]["format"] == "binary"
    converted = fluid.read_fields(cfd, last(copy))
    for name in a:
        assert np.array_equal(a[name], converted[name]), name


@pytest.mark.solver
def test_decomposed_equals_serial(runs: dict[tuple[str, int], Path]) -> None:
    """The same case run on 1 and on 2 ranks: same fields cell by cell, same E_k, at every time."""
    for fmt in ("ascii", "binary"):
        serial, decomposed = runs[fmt, 1], runs[fmt, 2]
        cfd_s, cfd_d = fluid.cfd_dir(serial), fluid.cfd_dir(decomposed)
        assert np.allclose(fluid.cell_volumes(cfd_d, decomposed=True), fluid.cell_volumes(cfd_s), rtol=1e-12)
        for ts, td in zip(fluid.foam_times(cfd_s), fluid.foam_times(cfd_d), strict=True):
            us, ud = fluid.read_field(cfd_s, "U", ts), fluid.read_field(cfd_d, "U", td)
            assert np.allclose(us, ud, rtol=0, atol=1e-9 * LID)
        es, ed = fluid_energy.fluid_energies(serial), fluid_energy.fluid_energies(decomposed)
        assert np.allclose(es["t"], ed["t"], rtol=1e-12)
        assert np.allclose(es[["Ekx_f", "Eky_f"]], ed[["Ekx_f", "Eky_f"]], rtol=1e-10, atol=0)


@pytest.mark.solver
def test_missing_voidfraction_is_an_error(runs: dict[tuple[str, int], Path], tmp_path: Path) -> None:
    copy = tmp_path / "case"
    shutil.copytree(runs["ascii", 1], copy)
    (copy / "CFD" / last(copy).name / "voidfraction").unlink()
    with pytest.raises(fluid.FluidOutputError, match="no voidfraction"):
        fluid_energy.fluid_energies(copy)


# --- mesh and energies --------------------------------------------------------


@pytest.mark.solver
def test_cell_volumes_match_openfoam_and_scene(runs: dict[tuple[str, int], Path], scene: Scene, tmp_path: Path) -> None:
    uniform = (scene.numerics.cell_size * scene.d_p) ** 3
    length, height, width = scene.size
    for fmt in ("ascii", "binary"):  # blockMesh writes the mesh in the controlDict's format
        volumes = fluid.cell_volumes(fluid.cfd_dir(runs[fmt, 1]))
        assert volumes.shape == (600,)
        assert np.allclose(volumes, uniform, rtol=1e-12)
        assert math.isclose(volumes.sum(), length * height * width, rel_tol=1e-12)
    copy = tmp_path / "case"
    shutil.copytree(runs["ascii", 1], copy)
    foam(copy / "CFD", "postProcess", "-func", "writeCellVolumes", "-time", "0")
    openfoam = FoamFieldFile(copy / "CFD" / "0" / "V").internal_field
    assert np.allclose(fluid.cell_volumes(copy / "CFD"), openfoam, rtol=1e-10)


@pytest.mark.solver
def test_cavity_energy_physics(runs: dict[tuple[str, int], Path], scene: Scene) -> None:
    """Fluid at rest at t = 0, then energy grows under the lid and stays below 1/2 rho V U_lid^2."""
    energies = fluid_energy.fluid_energies(runs["ascii", 1])
    assert list(energies.columns) == fluid_energy.ENERGY_COLUMNS
    assert energies.loc[0, "t"] == 0 and energies.loc[0, "Ekx_f"] == energies.loc[0, "Eky_f"] == 0
    assert (np.diff(energies["Ekx_f"]) > 0).all() and (np.diff(energies["Eky_f"]) > 0).all()
    assert (energies["Ekx_f"] > energies["Eky_f"]).iloc[1:].all()  # the lid drives x; v comes from the walls
    assert scene.fluid is not None
    bound = 0.5 * scene.fluid.rho_f * math.prod(scene.size) * LID**2
    assert (energies["Ekx_f"] + energies["Eky_f"] < bound).all()


@pytest.mark.solver
def test_energy_equals_independent_sum_from_foam_to_vtk(runs: dict[tuple[str, int], Path], scene: Scene) -> None:
    """E_k from the time directories = eq. 25 summed over foamToVTK's cells (pyvista's volumes, Float32 data)."""
    import pyvista

    case = runs["ascii", 1]
    cfd = fluid.cfd_dir(case)
    foam(cfd, "foamToVTK")  # XML: VTK/CFD_<index>.vtm + CFD_<index>/internal.vtu (v1912 default)
    energies = fluid_energy.fluid_energies(case)
    series = fluid.foam_vtk_series(cfd / "VTK")
    assert np.allclose([t for t, _ in series], energies["t"], rtol=1e-12)
    assert scene.fluid is not None
    for (_t, path), (_, row) in zip(series, energies.iterrows(), strict=True):
        mesh = fluid.read_foam_vtk(path)
        assert isinstance(mesh, pyvista.UnstructuredGrid) and mesh.n_cells == 600
        cells = fluid.vtk_cell_fields(mesh)
        volume = np.asarray(mesh.compute_cell_sizes(length=False, area=False)["Volume"], dtype=np.float64)
        weight = 0.5 * scene.fluid.rho_f * volume * cells["voidfraction"]
        ekx, eky = np.sum(weight * cells["U"][:, 0] ** 2), np.sum(weight * cells["U"][:, 1] ** 2)
        assert math.isclose(ekx, row["Ekx_f"], rel_tol=1e-5, abs_tol=1e-30)
        assert math.isclose(eky, row["Eky_f"], rel_tol=1e-5, abs_tol=1e-30)


@pytest.mark.solver
def test_foam_to_vtk_xml_and_legacy_match_time_directories(runs: dict[tuple[str, int], Path]) -> None:
    case = runs["binary", 1]
    cfd = fluid.cfd_dir(case)
    foam(cfd, "foamToVTK", "-name", "VTKxml")
    foam(cfd, "foamToVTK", "-legacy", "-name", "VTKlegacy")
    xml, legacy = fluid.foam_vtk_series(cfd / "VTKxml"), fluid.foam_vtk_series(cfd / "VTKlegacy")
    assert [p.suffix for _, p in xml] == [".vtm"] * 6 and [p.suffix for _, p in legacy] == [".vtk"] * 6
    times = fluid.foam_times(cfd)
    for time, (tx, px), (tl, pl) in zip(times, xml, legacy, strict=True):
        assert math.isclose(tx, time.time, rel_tol=1e-12) and math.isclose(tl, time.time, rel_tol=1e-12)
        a, b = fluid.vtk_cell_fields(fluid.read_foam_vtk(px)), fluid.vtk_cell_fields(fluid.read_foam_vtk(pl))
        for name in ("U", "p", "voidfraction"):
            exact = fluid.read_field(cfd, name, time)
            scale = max(np.abs(exact).max(), 1e-30)
            assert np.array_equal(a[name], b[name]), name  # both Float32 copies of the same values
            assert np.allclose(a[name], exact, rtol=0, atol=1e-6 * scale), name  # cell order = OpenFOAM's


@pytest.mark.solver
def test_couette_energy_is_analytic(rendered: Path, scene: Scene, tmp_path: Path) -> None:
    """x-periodic box under a lid: steady plane Couette flow u = U y/H, v = 0.

    On the uniform mesh the linear profile solves the discrete equations
    exactly (central differences, half-cell wall gradients), so with cell
    centres y_j = (j + 1/2) H/n_y, E_kx^f = 1/2 rho_f V_c n_x n_z U^2
    sum_j ((j + 1/2)/n_y)^2 and E_ky^f = 0. nu = 1e-4 m^2/s gives a decay time
    H^2/(pi^2 nu) = 0.26 s of the slowest transient mode; 100 implicit steps
    of 0.1 s damp it by e^-32.
    """
    case = pimple_case(rendered, tmp_path / "couette", dt=0.1, n_steps=100, write_every=100, periodic_x=True, nu=1e-4)
    energies = fluid_energy.fluid_energies(case)
    nx, ny, nz = 15, 8, 5
    assert scene.fluid is not None
    cell = (scene.numerics.cell_size * scene.d_p) ** 3
    exact = 0.5 * scene.fluid.rho_f * cell * nx * nz * LID**2 * sum(((j + 0.5) / ny) ** 2 for j in range(ny))
    assert list(energies["t"]) == pytest.approx([0.0, 10.0])
    assert math.isclose(energies["Ekx_f"].iloc[-1], exact, rel_tol=1e-8)
    assert energies["Eky_f"].iloc[-1] < 1e-12 * exact


# --- LIGGGHTS VTK and the series ----------------------------------------------

GRAINS = """{lattice}
{gravity}
fix integr all nve/sphere
dump text all custom {every} {text} id type x y z vx vy vz radius
dump_modify text sort id
{vtk}
run {steps}
"""


def fall(folder: Path, **values: object) -> None:
    """The free fall of GRAINS in `folder`, with its dumps."""
    folder.mkdir(parents=True, exist_ok=True)
    dt = values.pop("dt")
    (folder / "in.test").write_text(GRAINS.format(lattice=free_grains(dt), **values))  # type: ignore[arg-type]
    liggghts(folder, "-in", "in.test")


def resting_grain_dumps(folder: Path, dt: float, every: int, steps: int) -> None:
    """Text dumps (dump.<step>.liggghts) of eight grains at rest, a frame every `every` steps:
    the particle side of a coupled case's output, with frames at the CFD write times."""
    fall(folder, dt=dt, every=every, steps=steps, text="dump.*.liggghts", gravity="", vtk="")


@pytest.mark.solver
def test_liggghts_custom_vtk_matches_text_dump(tmp_path: Path) -> None:
    """dump custom/vtk (legacy POLYDATA, read by pyvista) and dump custom of the same free fall agree."""
    fall(
        tmp_path,
        dt=1e-5,
        every=100,
        steps=1100,
        text="dump.*.txt",
        gravity="fix grav all gravity 9.81 vector 0 -1 0",
        vtk="dump vtk all custom/vtk 100 part_*.vtk id type x y z vx vy vz radius",
    )
    text = list(read_frames(tmp_path, pattern="dump.*.txt"))
    vtk = list(fluid.read_particle_vtk_frames(tmp_path, "part_*.vtk"))
    assert [f.step for f in vtk] == [f.step for f in text] == list(range(0, 1101, 100))
    for a, b in zip(text, vtk, strict=True):
        order = np.argsort(b["id"])
        assert np.array_equal(a["id"], b["id"][order]) and np.array_equal(a["type"], b["type"][order])
        for name in ("x", "y", "z", "vx", "vy", "vz", "radius"):
            assert np.allclose(a[name], b[name][order], rtol=1e-5, atol=1e-9), name
        assert np.allclose(b.box, [[0, 0.02], [0, 0.02], [0, 0.004]])
    t = 1100 * 1e-5
    assert np.allclose(vtk[-1]["vy"], -9.81 * t, rtol=1e-3)  # free fall


@pytest.mark.solver
def test_series_gets_fluid_energies_at_frame_times(
    runs: dict[tuple[str, int], Path], scene: Scene, rendered: Path, tmp_path: Path
) -> None:
    """analyze_case: Ekx_f, Eky_f in series.csv where CFD output exists (serial or decomposed), absent otherwise."""
    every = DEM_STEPS_PER_CFD_STEP * WRITE_EVERY  # a frame per CFD write, as in a coupled run
    dumps = tmp_path / "dumps"
    resting_grain_dumps(dumps, scene.dt, every, N_STEPS * DEM_STEPS_PER_CFD_STEP)
    for key in (("ascii", 1), ("binary", 2)):
        case = tmp_path / f"case{key[1]}"
        shutil.copytree(runs[key], case)
        shutil.copytree(dumps, case / DUMP_DIR)
        series_file, _ = analyze_case(case, pictures=False)
        table = pd.read_csv(series_file)
        energies = fluid_energy.fluid_energies(case)
        assert len(table) == len(energies) == N_STEPS // WRITE_EVERY + 1
        assert np.allclose(table["t"], energies["t"], rtol=1e-9, atol=0)
        assert np.allclose(table[["Ekx_f", "Eky_f"]], energies[["Ekx_f", "Eky_f"]], rtol=1e-12, atol=0)
        assert (table["Ekx_f"].iloc[1:] > 0).all()
    # a frame without a CFD time directory gets NaN
    shutil.rmtree(tmp_path / "case1" / "CFD" / fluid.foam_times(tmp_path / "case1" / "CFD")[2].name)
    table = pd.read_csv(analyze_case(tmp_path / "case1", pictures=False)[0])
    assert table["Ekx_f"].isna().tolist() == [False, False, True, False, False, False]
    # a rendered case that has not run (0/ only) and a dry case: no fluid columns
    dry_scene = preset("free-fall", "M", RESOLUTION)
    for case, scene_of in ((tmp_path / "not_run", None), (tmp_path / "dry", dry_scene)):
        if scene_of is None:
            shutil.copytree(rendered, case)
        else:
            render_case(scene_of, case)
        shutil.copytree(dumps, case / DUMP_DIR)
        assert not fluid.has_fluid_output(case)
        table = pd.read_csv(analyze_case(case, pictures=False)[0])
        assert "Ekx_f" not in table and "Eky_f" not in table and len(table) == N_STEPS // WRITE_EVERY + 1


@pytest.mark.solver
def test_analysis_of_a_killed_run_skips_its_cut_cfd_time_and_dump(
    runs: dict[tuple[str, int], Path], scene: Scene, tmp_path: Path
) -> None:
    """A run killed while it wrote its last CFD time and dump: the analysis reads everything before them,
    names what it skipped, and refuses (strict) without a `notify`. The cut U file is refused in
    milliseconds (foamlib 1.7 alone takes exponential time over a cut list: >20 s for 2 kB)."""
    every = DEM_STEPS_PER_CFD_STEP * WRITE_EVERY
    case = tmp_path / "killed"
    shutil.copytree(runs[("ascii", 1)], case)
    resting_grain_dumps(case / DUMP_DIR, scene.dt, every, N_STEPS * DEM_STEPS_PER_CFD_STEP)
    last_time = fluid.foam_times(case / "CFD")[-1]
    u_file = case / "CFD" / last_time.name / "U"
    u_file.write_bytes(u_file.read_bytes()[: len(u_file.read_bytes()) // 3])
    dump = sorted((case / DUMP_DIR).glob("dump*"), key=lambda p: int(p.name.split(".")[1]))[-1]
    dump.write_bytes(dump.read_bytes()[:-7])
    with pytest.raises(fluid.FluidOutputError, match="incomplete"):
        fluid_energy.fluid_energies(case)
    notes: list[str] = []
    start = perf_counter()
    table = pd.read_csv(analyze_case(case, pictures=False, notify=notes.append)[0])
    assert perf_counter() - start < 30
    assert len(table) == N_STEPS // WRITE_EVERY  # all frames but the cut one
    assert not table["Ekx_f"].isna().any()  # each complete frame has its complete CFD time
    assert any(f"incomplete CFD time {last_time.name}" in n for n in notes)
    assert any(f"incomplete dump {dump.name}" in n for n in notes)


def test_match_times() -> None:
    index = fluid.match_times(np.array([0.0, 1.0, 2.0, 2.6]), np.array([2.0 + 1e-13, 0.0, 1.0]), 1e-9)
    assert list(index) == [1, 2, 0, -1]
    assert list(fluid.match_times(np.array([0.0]), np.array([]), 1.0)) == [-1]
