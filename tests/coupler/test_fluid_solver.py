"""The built-in coupler's fluid solver (cfdem_collapse.coupler.fluid), checked against OpenFOAM v1912.

Real pimpleFoam / blockMesh / postProcess / foamToVTK runs (Debian OpenFOAM v1912), no mocks:

1. start-up flows against pimpleFoam on the identical mesh, BCs, time step and PISO settings:
   a body-force-driven plane channel (walls y = 0, H; cyclic x, z) and an impulsively started
   inflow between walls x = 0, L (inlet y = 0, outlet y = H);
2. implicit Ksl exchange (Darcy/Brinkman) at Ksl dt / rho = 100;
3. no spurious currents in a quiescent fluid with a spatially varying voidfraction;
4. superficial inflow through a packed (alpha = 0.4) band with an Ergun-type Ksl: momentum balance;
5. write_openfoam read back by OpenFOAM on the blockMesh mesh of the same box.

"Facts" = /work/shared/reference/cfdemcoupling-facts.md (sections 1.2-1.3: cfdemSolverPiso, model A).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from foamlib import FoamCase

from cfdem_collapse.coupler.fluid import (
    PATCH_NAMES,
    Boundaries,
    FluidSolver,
    Inlet,
    Outlet,
    Periodic,
    Wall,
    blockmesh_dict,
)
from tests.conftest import foam, foam_header

pytestmark = pytest.mark.solver


def _pimple_case(
    case: Path, shape, h, nu, dt, n_steps, n_write, bc: Boundaries, g=(0.0, 0.0, 0.0), scheme="linear", n_corr=2
) -> Path:
    """A pimpleFoam (PISO mode: 1 outer corrector) case identical to FluidSolver's setup."""
    for d in ("0", "constant", "system"):
        (case / d).mkdir(parents=True, exist_ok=True)
    (case / "system/blockMeshDict").write_text(blockmesh_dict(shape, h, bc))
    end = dt * n_steps
    (case / "system/controlDict").write_text(
        foam_header("controlDict", "dictionary")
        + f"""
application pimpleFoam; startFrom startTime; startTime 0; stopAt endTime; endTime {end!r};
deltaT {dt!r}; writeControl timeStep; writeInterval {n_write}; purgeWrite 0; writeFormat ascii;
writePrecision 14; writeCompression off; timeFormat general; timePrecision 10; runTimeModifiable false;
adjustTimeStep no;
"""
    )
    (case / "system/fvSchemes").write_text(
        foam_header("fvSchemes", "dictionary")
        + f"""
ddtSchemes {{ default Euler; }}
gradSchemes {{ default Gauss linear; }}
divSchemes {{ default none; div(phi,U) Gauss {scheme}; div((nuEff*dev2(T(grad(U))))) Gauss linear; }}
laplacianSchemes {{ default Gauss linear corrected; }}
interpolationSchemes {{ default linear; }}
snGradSchemes {{ default corrected; }}
"""
    )
    (case / "system/fvSolution").write_text(
        foam_header("fvSolution", "dictionary")
        + f"""
solvers
{{
    p {{ solver PCG; preconditioner DIC; tolerance 1e-12; relTol 0; }}
    pFinal {{ $p; }}
    "(U|UFinal)" {{ solver PBiCGStab; preconditioner DILU; tolerance 1e-13; relTol 0; }}
}}
PIMPLE {{ momentumPredictor yes; nOuterCorrectors 1; nCorrectors {n_corr}; nNonOrthogonalCorrectors 0;
         pRefCell 0; pRefValue 0; }}
"""
    )
    (case / "constant/transportProperties").write_text(
        foam_header("transportProperties", "dictionary") + f"transportModel Newtonian;\nnu {nu!r};\n"
    )
    (case / "constant/turbulenceProperties").write_text(
        foam_header("turbulenceProperties", "dictionary") + "simulationType laminar;\n"
    )
    if any(g):  # body force per unit mass, fully explicit (Su), everywhere
        (case / "constant/fvOptions").write_text(
            foam_header("fvOptions", "dictionary")
            + f"""
bodyForce
{{
    type vectorSemiImplicitSource;
    active yes;
    selectionMode all;
    volumeMode specific;
    injectionRateSuSp {{ U (({g[0]!r} {g[1]!r} {g[2]!r}) 0); }}
}}
"""
        )
    ub, pb = [], []
    for d in range(3):
        for s in (0, 1):
            name, b = PATCH_NAMES[d][s], bc.face(d, s)
            if isinstance(b, Periodic):
                ub.append(f"{name} {{ type cyclic; }}")
                pb.append(f"{name} {{ type cyclic; }}")
            elif isinstance(b, (Wall, Inlet)):
                v = b.velocity
                ub.append(f"{name} {{ type fixedValue; value uniform ({v[0]!r} {v[1]!r} {v[2]!r}); }}")
                pb.append(f"{name} {{ type zeroGradient; }}")
            else:
                assert isinstance(b, Outlet)
                ub.append(f"{name} {{ type zeroGradient; }}")
                pb.append(f"{name} {{ type fixedValue; value uniform {b.p!r}; }}")
    body = "\nboundaryField\n{\n"
    (case / "0/U").write_text(
        foam_header("U", "volVectorField") + "dimensions [0 1 -1 0 0 0 0];\n"
        "internalField uniform (0 0 0);" + body + "\n".join(ub) + "\n}\n"
    )
    (case / "0/p").write_text(
        foam_header("p", "volScalarField") + "dimensions [0 2 -2 0 0 0 0];\n"
        "internalField uniform 0;" + body + "\n".join(pb) + "\n}\n"
    )
    foam(case, "blockMesh")
    foam(case, "pimpleFoam")
    return case


def _foam_cells(values, shape) -> np.ndarray:
    """OpenFOAM cell list (x fastest, then y, then z) -> (nx, ny, nz, ...) array."""
    a = np.asarray(values, dtype=float)
    nx, ny, nz = shape
    return a.reshape((nz, ny, nx) + a.shape[1:]).transpose((2, 1, 0) + tuple(range(3, a.ndim + 2)))


# ---------------------------------------------------------------------------------------------
# 1. pimpleFoam comparisons
def test_channel_startup_matches_pimplefoam(tmp_path: Path) -> None:
    """Body-force-driven plane channel started from rest: profiles at two times."""
    shape, h, nu, rho, dt, g = (1, 20, 1), 0.05, 0.05, 1000.0, 0.05, 1.0
    n_steps, n_write = 100, 20
    bc = Boundaries.channel()
    case = _pimple_case(tmp_path / "channel", shape, h, nu, dt, n_steps, n_write, bc, g=(g, 0.0, 0.0))
    fc = FoamCase(case)
    solver = FluidSolver(shape, h, nu, rho, dt, bc, convection="linear")
    f = np.zeros(shape + (3,))
    f[..., 0] = rho * g
    for k in range(1, n_steps + 1):
        rep = solver.step(f_expl=f)
        assert rep.continuity_error < 1e-10
        if k % n_write == 0:
            U_of = _foam_cells(fc[k * dt]["U"].internal_field, shape)
            u = solver.u
            err = np.abs(u - U_of).max() / np.abs(U_of).max()
            assert err < 0.02, (k, err)
            assert err < 1e-6, (k, err)  # same discretisation on this mesh: agreement to solver tolerance
    # still a start-up flow at the end (nu t / H^2 = 0.25): centre velocity below Poiseuille's
    u_centre = solver.u[0, shape[1] // 2, 0, 0]
    assert 0.3 < u_centre / (g * (shape[1] * h) ** 2 / (8 * nu)) < 0.95


@pytest.mark.parametrize("scheme", ["linear", "limitedLinear"])
def test_developing_inflow_matches_pimplefoam(tmp_path: Path, scheme: str) -> None:
    """Impulsively started inflow (uniform inlet y = 0, outlet y = H, walls x = 0, L), Re = 16.

    The inlet corners (uniform inflow meeting no-slip walls) are a singularity where MAC and
    collocated schemes differ by O(1) in the first cell rows; profiles are compared at y >= 5 h.
    """
    shape, h, nu, rho, dt, u0 = (16, 40, 1), 0.005, 5e-4, 1000.0, 0.005, 0.1
    n_steps, n_write = 60, 30
    bc = Boundaries.bed_inflow(u0)
    of_scheme = "limitedLinear 1" if scheme == "limitedLinear" else scheme
    case = _pimple_case(tmp_path / "inflow", shape, h, nu, dt, n_steps, n_write, bc, scheme=of_scheme)
    fc = FoamCase(case)
    solver = FluidSolver(shape, h, nu, rho, dt, bc, convection=scheme)
    errs = []
    for k in range(1, n_steps + 1):
        rep = solver.step()
        assert rep.continuity_error < 1e-9
        if k % n_write == 0:
            U_of = _foam_cells(fc[k * dt]["U"].internal_field, shape)
            u = solver.u
            scale = np.abs(U_of).max()
            err_far = np.abs(u - U_of)[:, 5:].max() / scale
            errs.append(err_far)
            assert err_far < 0.02, (k, err_far)
            for j in (5, 10, 20, 30, 39):  # v(x) profiles at several heights
                assert np.abs(u[:, j, 0, 1] - U_of[:, j, 0, 1]).max() / scale < 0.02
    # the flow is developing: centreline v well above the inlet value, below the Poiseuille 1.5 u0
    assert 1.2 * u0 < solver.u[shape[0] // 2, 20, 0, 1] < 1.5 * u0


# ---------------------------------------------------------------------------------------------
# 2. implicit exchange
def test_darcy_implicit_exchange_periodic() -> None:
    """alpha = 0.5, Ksl dt/rho = 100, fully periodic: u -> Us + f/Ksl, stable from the first step."""
    shape, h, nu, rho, dt = (4, 4, 4), 1e-3, 1e-6, 1000.0, 1e-3
    ksl_val = 100.0 * rho / dt  # Ksl dt / rho = 100
    bc = Boundaries(left=Periodic(), right=Periodic(), bottom=Periodic(), top=Periodic())
    solver = FluidSolver(shape, h, nu, rho, dt, bc)
    alpha = np.full(shape, 0.5)
    ksl = np.full(shape, ksl_val)
    f = np.zeros(shape + (3,))
    f[..., 0] = 2.0e5  # N/m^3
    us = np.zeros(shape + (3,))
    for _ in range(10):
        rep = solver.step(alpha, alpha, ksl, us, f)
        assert rep.max_cfl < 1.0
    assert np.allclose(solver.u[..., 0], f[..., 0] / ksl_val, rtol=1e-10, atol=0)
    assert np.abs(solver.u[..., 1:]).max() < 1e-14
    us[..., 2] = 0.003
    for _ in range(10):
        solver.step(alpha, alpha, ksl, us, f)
    assert np.allclose(solver.u[..., 0], f[..., 0] / ksl_val, rtol=1e-10)
    assert np.allclose(solver.u[..., 2], 0.003, rtol=1e-10)


@pytest.mark.parametrize("model_type", ["A", "B"])
def test_brinkman_channel_implicit_exchange(model_type: str) -> None:
    """alpha = 0.5, Ksl dt/rho = 100 between walls y = 0, H: u = f/Ksl (1 - cosh(y'/d)/cosh(H/2d)), with the
    Brinkman layer d = sqrt(e nu rho / Ksl) of the viscous term div(e nu grad U): e = eps under model A, 1 under
    model B (cfdemCloud.C voidfractionNuEff), a layer 1/sqrt(eps) = 1.41 times thicker."""
    shape, nu, rho, dt = (2, 40, 1), 1e-3, 1000.0, 0.01
    eps, ksl_val, fx = 0.5, 100.0 * rho / dt, 1.0e4
    h = np.sqrt(eps * nu * rho / ksl_val) / 3.0
    delta = np.sqrt((eps if model_type == "A" else 1.0) * nu * rho / ksl_val)  # Brinkman layer thickness
    H = shape[1] * h
    solver = FluidSolver(shape, h, nu, rho, dt, Boundaries.channel(), model_type=model_type)
    alpha = np.full(shape, eps)
    ksl = np.full(shape, ksl_val)
    f = np.zeros(shape + (3,))
    f[..., 0] = fx
    for _ in range(30):
        rep = solver.step(alpha, alpha, ksl, None, f)
    assert rep.continuity_error < 1e-12
    y = (np.arange(shape[1]) + 0.5) * h
    u_exact = fx / ksl_val * (1.0 - np.cosh((y - H / 2) / delta) / np.cosh(H / (2 * delta)))
    u = solver.u[0, :, 0, 0]
    assert u[shape[1] // 2] == pytest.approx(u_exact[shape[1] // 2], rel=1e-3)  # core: u = f/Ksl
    assert np.abs(u - u_exact).max() / u_exact.max() < 0.02


# ---------------------------------------------------------------------------------------------
# 3. no spurious currents
def _alpha_field(shape, rng) -> np.ndarray:
    x, y, _z = np.meshgrid(*[np.linspace(0, 1, n) for n in shape], indexing="ij")
    a = 0.7 + 0.25 * np.sin(5 * x) * np.cos(4 * y + 1) + 0.05 * rng.random(shape)
    return np.clip(a, 0.4, 1.0)


@pytest.mark.parametrize("model_type", ["A", "B"])
@pytest.mark.parametrize("hydrostatic", [False, True])
def test_quiescent_varying_alpha_no_spurious_currents(hydrostatic: bool, model_type: str) -> None:
    """Time-constant alpha(x) in [0.4, 1], Ksl > 0, Us = 0, closed box: U stays 0.

    With ``hydrostatic`` a weight acts on the fluid: model A's momentum equation has -eps grad p, so
    f = rho alpha g (the alpha rho g term of J19 eq. C.1a) is what grad p = g balances exactly; model
    B's has -grad p (cfdemSolverPiso.C), so there it is f = rho g. The other model's weight would need
    grad p = g / alpha (A) or alpha g (B), which is no gradient where alpha varies across the box: it
    must set the fluid moving, which tells the two momentum equations apart.
    """
    rng = np.random.default_rng(1)
    shape, h, nu, rho, dt = (25, 14, 5), 0.004, 1e-6, 1000.0, 1e-3
    alpha = _alpha_field(shape, rng)
    ksl = 1e6 * (1 - alpha) + 10.0
    g = -9.81

    def run(weight_alpha: np.ndarray | None) -> FluidSolver:
        solver = FluidSolver(shape, h, nu, rho, dt, Boundaries.scene_box(), model_type=model_type)
        f = np.zeros(shape + (3,))
        if weight_alpha is not None:
            f[..., 1] = rho * weight_alpha * g
        for _ in range(20):
            rep = solver.step(alpha, alpha, ksl, np.zeros(shape + (3,)), f)
            assert rep.continuity_error < 1e-10
        return solver

    balanced, unbalanced = (alpha, np.ones(shape)) if model_type == "A" else (np.ones(shape), alpha)
    solver = run(balanced if hydrostatic else None)
    assert np.abs(solver.u).max() < 1e-10
    if hydrostatic:
        assert np.abs(run(unbalanced).u).max() > 1e-4  # m/s
        face_gradient = [np.diff(solver.p, axis=d) / h for d in range(3)]  # hydrostatic between every two cells
        assert np.allclose(face_gradient[1], g, rtol=1e-8)
        assert max(np.abs(face_gradient[d]).max() for d in (0, 2)) < 1e-8
        gp = solver.grad_p()  # OpenFOAM's Gauss linear with zeroGradient p: halved in wall cells
        assert np.allclose(gp[:, 1:-1, :, 1], g, rtol=1e-8)
        assert np.allclose(gp[:, [0, -1], :, 1], g / 2, rtol=1e-8)


@pytest.mark.parametrize("open_top", [False, True])
def test_continuity_with_changing_alpha(open_top: bool) -> None:
    """alpha changing in time (a packed blob moving): d alpha/dt + div(alpha U) = 0 to solver tolerance.

    In the closed box the blob's solid volume is kept exactly constant (else no velocity field can
    satisfy continuity: the mean of d alpha/dt is removed and reported as ``incompatibility``).
    """
    shape, h, nu, rho, dt = (25, 14, 5), 0.004, 1e-6, 1000.0, 1e-3
    bc = Boundaries(top=Outlet()) if open_top else Boundaries.scene_box()
    solver = FluidSolver(shape, h, nu, rho, dt, bc)
    xc = solver.cell_centres().reshape(shape + (3,))
    old = None
    for k in range(10):
        x0 = 0.03 + 0.002 * k
        blob = np.exp(-((xc[..., 0] - x0) ** 2 + (xc[..., 1] - 0.025) ** 2) / 0.01**2)
        alpha = 1.0 - 0.6 * blob / blob.max() if open_top else 1.0 - 0.6 * blob * (50.0 / blob.sum())
        us = np.zeros(shape + (3,))
        us[..., 0] = 2.0 * (1 - alpha)
        rep = solver.step(alpha, alpha if old is None else old, 1e5 * (1 - alpha), us)
        old = alpha
        assert abs(rep.incompatibility) < 1e-12
        assert rep.continuity_error < 1e-9
        assert rep.continuity_error_full == pytest.approx(rep.continuity_error, abs=1e-12)
    assert np.abs(solver.u).max() > 1e-3  # the moving blob displaces fluid


def test_cfdem_default_without_ddt_alpha() -> None:
    """ddt_alpha=False (cfdemSolverPiso's useDDTvoidfraction off): div(eps U) = 0 instead.

    The moving blob then displaces no fluid through the pressure equation, and the true
    continuity residual (continuity_error_full) is |d alpha/dt|.
    """
    shape, h, dt = (25, 14, 5), 0.004, 1e-3
    solver = FluidSolver(shape, h, 1e-6, 1000.0, dt, Boundaries.scene_box(), ddt_alpha=False)
    xc = solver.cell_centres().reshape(shape + (3,))
    old = None
    for k in range(5):
        blob = np.exp(-((xc[..., 0] - 0.03 - 0.002 * k) ** 2 + (xc[..., 1] - 0.025) ** 2) / 0.01**2)
        alpha = 1.0 - 0.6 * blob * (50.0 / blob.sum())
        rep = solver.step(alpha, alpha if old is None else old)
        assert rep.continuity_error < 1e-10
        if old is not None:
            assert rep.continuity_error_full == pytest.approx(np.abs(alpha - old).mean() / dt, rel=1e-6)
        old = alpha


# ---------------------------------------------------------------------------------------------
# 4. packed band with superficial inflow
def _ergun_ksl(eps: np.ndarray, d: float, mu: float, rho: float, u_sup: float) -> np.ndarray:
    """Ksl such that Ksl u_sup / eps^2 is the Ergun pressure gradient (0 where eps = 1)."""
    k = 150.0 * mu * (1 - eps) ** 2 / (eps * d**2) + 1.75 * rho * (1 - eps) * abs(u_sup) / (eps * d)
    return np.where(eps < 1.0, k, 0.0)


#: The packed-band inflow cases: cells of 4 mm, water-like fluid, d = 1 mm grains at eps = 0.4.
BAND_H, BAND_NU, BAND_RHO, BAND_DT, BAND_D, BAND_U = 0.004, 1e-6, 1000.0, 2e-3, 1e-3, 2e-3
#: Ergun's pressure gradient (Pa/m) through that band at the superficial velocity BAND_U.
BAND_ERGUN_GRADIENT = 150 * BAND_NU * BAND_RHO * 0.6**2 * BAND_U / (
    0.4**3 * BAND_D**2
) + 1.75 * BAND_RHO * 0.6 * BAND_U**2 / (0.4**3 * BAND_D)


def _packed_band(shape: tuple[int, int, int], j0: int, j1: int, n_steps: int, periodic_x: bool):
    """A band of cells j0..j1-1 at eps = 0.4 (Ergun Ksl) under the inflow BAND_U, run n_steps."""
    solver = FluidSolver(
        shape, BAND_H, BAND_NU, BAND_RHO, BAND_DT, Boundaries.bed_inflow(BAND_U, periodic_x=periodic_x)
    )
    alpha = np.ones(shape)
    alpha[:, j0:j1] = 0.4
    ksl = _ergun_ksl(alpha, BAND_D, BAND_NU * BAND_RHO, BAND_RHO, BAND_U)
    for _ in range(n_steps):
        rep = solver.step(alpha, alpha, ksl)
    assert rep.continuity_error < 1e-10
    return solver, alpha, ksl


def test_packed_band_pressure_drop_is_momentum_balance() -> None:
    """Superficial inflow through a band alpha = 0.4 with an Ergun Ksl: eps dp/dy = -Ksl U/rho.

    Model A (facts 1.2): eps grad p = -(Ksl/rho) U with U = u_sup/eps, i.e.
    -dp/dy = Ksl u_sup / (rho eps^2) = the Ergun gradient. Checked in the band interior (exact),
    over the whole band (the integral of Ksl u_sup / (rho alpha^2) on the solver's faces), and
    against Ergun over the band thickness (linear face interpolation smears the two band edges).
    """
    h, rho, u_sup = BAND_H, BAND_RHO, BAND_U
    j0, j1 = 20, 40  # band cells j0 .. j1-1
    solver, alpha, ksl = _packed_band((4, 60, 1), j0, j1, 40, periodic_x=True)
    q = solver.face_alpha(alpha, 1) * solver.uf[1]  # superficial velocity on the y-faces
    assert np.allclose(q, u_sup, rtol=1e-9)  # mass conserved through the band
    assert np.allclose(solver.uf[1][:, j0 + 1 : j1], u_sup / 0.4, rtol=1e-9)  # interstitial in the band
    p = solver.p[0, :, 0] * rho  # Pa
    ergun_grad = BAND_ERGUN_GRADIENT
    inner = -np.diff(p[j0 + 2 : j1 - 2]) / h
    assert np.allclose(inner, ergun_grad, rtol=1e-6)
    # whole band: integral of Ksl u_sup/alpha^2 with the solver's face interpolation
    eps_f = 0.5 * (alpha[0, 1:, 0] + alpha[0, :-1, 0])
    ksl_f = 0.5 * (ksl[0, 1:, 0] + ksl[0, :-1, 0])
    dp_faces = ksl_f * u_sup / eps_f**2 * h  # per face between cells j and j+1
    dp_band = p[j0 - 2] - p[j1 + 1]
    assert dp_band == pytest.approx(dp_faces[j0 - 2 : j1 + 1].sum(), rel=1e-3)
    # against Ergun x thickness: edge faces carry eps_f = 0.7, Ksl_f = Ksl/2 -> ~0.67 face lost
    L = (j1 - j0) * h
    assert dp_band == pytest.approx(ergun_grad * L, rel=0.05)
    # outside the band the pressure is flat (no drag, negligible viscous/inertial terms)
    assert abs(p[j1 + 3] - p[-1]) < 1e-6 * dp_band


def test_packed_band_with_walls_scene_like() -> None:
    """Same inflow between walls x = 0, L: the band still carries the Ergun drop (walls add little)."""
    h, rho, u_sup = BAND_H, BAND_RHO, BAND_U
    j0, j1 = 10, 30
    solver, alpha, ksl = _packed_band((10, 40, 2), j0, j1, 60, periodic_x=False)
    flux = (solver.face_alpha(alpha, 1) * solver.uf[1]).mean(axis=(0, 2))
    assert np.allclose(flux, u_sup, rtol=1e-9)  # mass: mean superficial velocity through every y-face row
    p = solver.p.mean(axis=(0, 2)) * rho
    ergun_grad = BAND_ERGUN_GRADIENT
    assert -(p[j1 - 3] - p[j0 + 2]) / ((j1 - j0 - 5) * h) == pytest.approx(ergun_grad, rel=0.02)


def test_inlet_ramp_via_set_boundaries() -> None:
    """An inlet ramp (as ErgunTestMPI's table) by changing the Inlet value between steps."""
    shape, h = (4, 10, 2), 0.004
    solver = FluidSolver(shape, h, 1e-6, 1000.0, 1e-3, Boundaries.bed_inflow(0.0, periodic_x=True))
    for k in range(1, 6):
        u_in = 0.002 * k
        solver.set_boundaries(Boundaries.bed_inflow(u_in, periodic_x=True))
        rep = solver.step()
        assert rep.continuity_error < 1e-10
        assert np.allclose(solver.uf[1][:, -1], u_in, rtol=1e-9)  # outlet flux follows the inlet
    with pytest.raises(ValueError):
        solver.set_boundaries(Boundaries.channel())  # BC kinds are fixed at construction


# ---------------------------------------------------------------------------------------------
# 5. OpenFOAM output
def test_write_openfoam_read_by_openfoam(tmp_path: Path) -> None:
    shape, h = (6, 4, 3), 0.01
    bc = Boundaries.bed_inflow(0.01)
    solver = FluidSolver(shape, h, 1e-3, 1000.0, 0.01, bc)
    for _ in range(3):
        solver.step()
    xc = solver.cell_centres().reshape(shape + (3,))
    solver.us = xc.copy()  # a field whose value tells where it was written
    solver.alpha = 0.5 + xc[..., 0]
    solver.ksl = 1e3 * xc[..., 1]
    case = tmp_path / "case"
    (case / "system").mkdir(parents=True)
    (case / "constant").mkdir()
    (case / "system/blockMeshDict").write_text(blockmesh_dict(shape, h, bc))
    (case / "system/controlDict").write_text(
        foam_header("controlDict", "dictionary")
        + """
application pimpleFoam; startFrom latestTime; startTime 0; stopAt endTime; endTime 1; deltaT 1;
writeControl timeStep; writeInterval 1;
"""
    )
    (case / "system/fvSchemes").write_text(
        foam_header("fvSchemes", "dictionary")
        + """
ddtSchemes { default Euler; } gradSchemes { default Gauss linear; } divSchemes { default none; }
laplacianSchemes { default Gauss linear corrected; } interpolationSchemes { default linear; }
snGradSchemes { default corrected; }
"""
    )
    (case / "system/fvSolution").write_text(foam_header("fvSolution", "dictionary") + "solvers {}\n")
    foam(case, "blockMesh")
    solver.write_openfoam(case / "0.1")
    foam(case, "postProcess", "-time", "0.1", "-func", "writeCellCentres")
    foam(case, "postProcess", "-time", "0.1", "-func", "mag(U)")
    foam(case, "foamToVTK", "-time", "0.1")
    assert list((case / "VTK").glob("*.vt*"))
    t = FoamCase(case)[0.1]
    C = _foam_cells(t["C"].internal_field, shape)
    assert np.allclose(C, xc, atol=1e-12)  # blockMesh cell order understood
    assert np.allclose(_foam_cells(t["Us"].internal_field, shape), C, atol=1e-9)
    assert np.allclose(_foam_cells(t["voidfraction"].internal_field, shape), 0.5 + C[..., 0], atol=1e-9)
    assert np.allclose(_foam_cells(t["U"].internal_field, shape), solver.u, rtol=1e-8, atol=1e-14)
    # postProcess writes with its default writePrecision 6
    assert np.allclose(_foam_cells(t["mag(U)"].internal_field, shape), np.linalg.norm(solver.u, axis=-1), rtol=1e-5)
    assert np.allclose(_foam_cells(t["p"].internal_field, shape), solver.p, rtol=1e-8, atol=1e-14)
    assert t["p"].boundary_field["top"]["type"] == "fixedValue"
    assert t["U"].boundary_field["bottom"]["type"] == "fixedValue"
    assert t["U"].boundary_field["front"]["type"] == "cyclic"


# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("shape", [(25, 14, 5), (75, 40, 5)])
def test_step_time(shape, record_property) -> None:
    """Time per step on the res-10 mesh (1750 cells) and the paper's (15000 cells), coupled-like input."""
    import time

    rng = np.random.default_rng(0)
    h = 0.3 / shape[0]
    solver = FluidSolver(shape, h, 1e-6, 1000.0, 1e-4, Boundaries.scene_box())
    xc = solver.cell_centres().reshape(shape + (3,))
    alpha = np.where(xc[..., 0] < 0.1, 0.42, 1.0) + 0.02 * rng.random(shape) * (xc[..., 0] < 0.1)
    ksl = 1e5 * (1 - alpha)
    us = np.zeros(shape + (3,))
    us[..., 0] = 0.05 * (alpha < 1)
    solver.step(alpha, alpha, ksl, us)
    n = 10
    t0 = time.perf_counter()
    for _ in range(n):
        rep = solver.step(alpha, alpha, ksl, us)
    per_step = (time.perf_counter() - t0) / n
    record_property("seconds_per_step", per_step)
    print(f"\n{shape}: {per_step * 1e3:.1f} ms/step, p iterations {rep.pressure_iterations}")
    assert rep.continuity_error < 1e-9
    assert per_step < 2.0


def test_flux_divergence_conserves_volume_and_is_exact_for_linear_fluxes() -> None:
    """div j of useDDTvoidfraction a: nothing leaves the closed box, and a linear j_x has div = its slope inside."""
    shape, h = (8, 6, 4), 0.002
    solver = FluidSolver(shape, h, 1e-6, 1000.0, 1e-4, Boundaries.scene_box())
    rng = np.random.default_rng(3)
    div = solver.flux_divergence(rng.normal(size=shape + (3,)))
    assert abs(div.sum()) < 1e-9 * np.abs(div).sum()  # walls in x, y; periodic z
    x = solver.cell_centres().reshape(shape + (3,))[..., 0]
    linear = np.zeros(shape + (3,))
    linear[..., 0] = 0.5 * x
    assert np.allclose(solver.flux_divergence(linear)[1:-1], 0.5, rtol=1e-12)
