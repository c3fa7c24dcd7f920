"""Fluid half of the built-in CFD-DEM coupler: volume-averaged incompressible flow, CFDEM model A.

What is solved
--------------
The equations of ``cfdemSolverPiso`` with ``modelType A`` (facts = /work/shared/reference/
cfdemcoupling-facts.md, sections 1.2 and 1.3; J19 = Jing et al. 2019, Appendix C.1, eq. C.1).
Per unit fluid density, with kinematic pressure p (p/rho, m^2/s^2), interstitial velocity U,
voidfraction eps, and **no gravity in the fluid** (hydrostatic buoyancy is the particles'
Archimedes force, facts 1.2)::

    d(eps U)/dt - U d(eps)/dt + div(phi U) - U div(phi)
        - div(eps nu grad U) - div(eps nu dev2(T(grad U)))
        = -eps grad p - (Ksl/rho) (U - Us) + f_expl/rho                              (M)
    d(eps)/dt + div(eps U) = 0                                                        (C)

where phi = eps_f U_f is the superficial face flux. The four first terms of (M) are
``eps dU/dt + (phi . grad) U`` (facts 1.2); discretised as CFDEM does (Euler):
``eps_old (U^{n+1} - U^n)/dt + sum_f F_f (U_f - U_P)`` with the flux F of the previous step.
``f_expl`` [N/m^3] is an extra explicit force density (per unit mixture volume) given by the
caller; ``Ksl`` [kg m^-3 s^-1] is the implicit momentum-exchange coefficient of implicitCouple
(facts 4.5), treated implicitly (it enters the diagonal of the momentum matrix, facts 1.2), so
``Ksl dt / (rho eps) >> 1`` is stable.

Continuity (C) includes d(eps)/dt (that is CFDEM's ``useDDTvoidfraction b``; cfdemSolverPiso's
default ``off`` drops it, facts 1.3 step 4; pass ``ddt_alpha=False`` for that behaviour).

Discretisation
--------------
Uniform Cartesian box, cubic cells of edge h, nx x ny x nz cells: x in [0, L] (flow direction),
y in [0, H] (vertical), z in [0, W]. Staggered (MAC) grid: p, eps, Ksl, Us, f_expl at cell
centres; component c of U on the faces normal to c, so the face flux needs no Rhie-Chow /
ddtCorr. Cell quantities are taken to faces/edges by linear interpolation (facts 1.6:
``interpolationSchemes linear``), zero-gradient at non-periodic boundaries.

One time step (PISO, facts 1.3), for each component c on its own face grid:

1. Momentum matrix A_c (implicit): ``eps_old_f/dt + Ksl_f/rho`` on the diagonal, convection with
   the old flux (``linear`` = central, ``upwind``, or ``limitedLinear`` = implicit upwind plus an
   explicit TVD deferred correction with OpenFOAM's limitedLinear(1) limiter, component-wise),
   diffusion ``-div(eps nu grad U_c)`` (eps at cell centres / cell edges). RHS b_c:
   ``eps_old_f U^n/dt + Ksl_f Us_f/rho + f_f/rho`` + the explicit transpose part
   ``div(eps nu dev2(T(grad U^n)))`` + boundary terms. Predictor: ``A_c U* = b_c - eps_f grad p^n``.
2. nCorrectors times: ``rA = 1/diag(A)``, ``HbyA = (b - offdiag(A) U)/diag(A)`` (contains
   ``rA Ksl Us/rho``, facts 1.3 steps 1-2); pressure equation
   ``div(eps_f^2 rA_f grad p) = div(eps_f HbyA) + d(eps)/dt`` (D = rA eps^2 for model A, facts 1.3
   step 3-4); ``U = HbyA - rA eps_f grad p`` (facts 1.3 step 6). The face flux eps_f U_f then
   satisfies (C) to the pressure-solver tolerance; `StepReport.continuity_error` reports
   ``sum |d(eps)/dt + div(eps U)| V_c / V_total`` [1/s] of the equation as solved, and
   ``continuity_error_full`` the same with the true (alpha - alpha_old)/dt even when
   ``ddt_alpha=False`` leaves it out of the pressure equation.

Pressure: SPD 7-point matrix solved by CG preconditioned with a pyamg smoothed-aggregation
hierarchy; the hierarchy is rebuilt only when CG needs more than ``amg_rebuild_iterations``
iterations (alpha/Ksl change every coupled step but slowly). Without any Outlet (closed or
periodic box) the pressure is fixed by doubling the diagonal of cell 0 (OpenFOAM's setReference),
and the mean of the right-hand side (a net d(eps)/dt no velocity field can satisfy) is removed
and reported as `StepReport.incompatibility`. Momentum: BiCGStab with Jacobi; its matrices are
filled into a fixed sparsity pattern (`_MomentumPattern`). BLAS is held to one thread during a
step (threadpoolctl, if installed).

Boundary conditions (`Boundaries`, one entry per box face; patch names of the project's blockMesh
dict: left/right = x 0/L, bottom/top = y 0/H, front/back = z 0/W):

* `Wall` (no-slip, optional tangential wall velocity): U fixedValue, p zeroGradient.
* `Inlet(velocity, alpha=1)`: U fixedValue, p zeroGradient; the face voidfraction is ``alpha``
  (default 1, as ErgunTestMPI's fixedValue 1: the velocity is then superficial).
* `Outlet(p=0)`: U zeroGradient, p fixedValue.
* `Periodic()`: cyclic; both faces of the pair must be periodic.

Interface: `FluidSolver` (``u``, ``p``, ``step``, ``cell_centres``, ``grad_p``, ``div_tau``,
``write_openfoam``); `blockmesh_dict` writes the matching OpenFOAM mesh dictionary. Cell ordering
of OpenFOAM's blockMesh for one block is x fastest, then y, then z; the arrays here are
(nx, ny, nz) and are flattened in Fortran order when written.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

try:  # optional: plain Jacobi-preconditioned CG is used without it
    import pyamg
except ImportError:  # pragma: no cover
    pyamg = None

try:  # optional: BLAS level-1 calls on ~1e4-long vectors are far slower multi-threaded
    from threadpoolctl import ThreadpoolController
except ImportError:  # pragma: no cover
    ThreadpoolController = None

_BLAS_CONTROLLER = None


def _single_thread_blas():
    """Context limiting BLAS to one thread (threadpoolctl), or a no-op without it.

    The solver's vectors are short (n ~ 1e4): OpenBLAS threads only add synchronisation, and on a
    2-core machine with a busy DEM process the dot products of CG slowed down ~8x (measured).
    """
    global _BLAS_CONTROLLER
    if ThreadpoolController is None:  # pragma: no cover
        import contextlib

        return contextlib.nullcontext()
    if _BLAS_CONTROLLER is None:
        _BLAS_CONTROLLER = ThreadpoolController()
    return _BLAS_CONTROLLER.limit(limits=1, user_api="blas")


Vec3 = tuple[float, float, float]


# ---------------------------------------------------------------------------------------------
# boundary conditions
@dataclass(frozen=True)
class Wall:
    """No-slip wall; ``velocity`` is the wall velocity (its normal component must be 0)."""

    velocity: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Inlet:
    """Fixed-value velocity inlet; ``alpha`` is the voidfraction on the face (1: superficial)."""

    velocity: Vec3
    alpha: float = 1.0


@dataclass(frozen=True)
class Outlet:
    """Zero-gradient velocity, fixed kinematic pressure ``p`` [m^2/s^2]."""

    p: float = 0.0


@dataclass(frozen=True)
class Periodic:
    """Cyclic pair (both faces of a direction)."""


BC = Wall | Inlet | Outlet | Periodic

#: Patch names per (direction, side), as in case_templates/CFD/system/blockMeshDict.j2.
PATCH_NAMES = (("left", "right"), ("bottom", "top"), ("front", "back"))


@dataclass(frozen=True)
class Boundaries:
    """One boundary condition per face of the box (see module docstring)."""

    left: BC = Wall()
    right: BC = Wall()
    bottom: BC = Wall()
    top: BC = Wall()
    front: BC = Periodic()
    back: BC = Periodic()

    def __post_init__(self) -> None:
        for d, (a, b) in enumerate(PATCH_NAMES):
            pa, pb = isinstance(getattr(self, a), Periodic), isinstance(getattr(self, b), Periodic)
            if pa != pb:
                raise ValueError(f"{a}/{b}: Periodic must be given on both faces")
            for side, name in enumerate((a, b)):
                bc = getattr(self, name)
                if isinstance(bc, Wall) and bc.velocity[d] != 0.0:
                    raise ValueError(f"{name}: wall velocity must be tangential")
                if isinstance(bc, Inlet) and not 0.0 < bc.alpha <= 1.0:
                    raise ValueError(f"{name}: inlet alpha must be in (0, 1]")

    def face(self, d: int, side: int) -> BC:
        return getattr(self, PATCH_NAMES[d][side])

    def periodic(self, d: int) -> bool:
        return isinstance(self.face(d, 0), Periodic)

    @classmethod
    def scene_box(cls) -> Boundaries:
        """The collapse scene: walls x = 0, L and y = 0, H; periodic z."""
        return cls()

    @classmethod
    def bed_inflow(cls, u_superficial: float, p_out: float = 0.0, periodic_x: bool = False) -> Boundaries:
        """Superficial inflow +y through the bottom, outlet (p = p_out) at the top; walls or periodic x."""
        side: BC = Periodic() if periodic_x else Wall()
        return cls(left=side, right=side, bottom=Inlet((0.0, u_superficial, 0.0)), top=Outlet(p_out))

    @classmethod
    def channel(cls) -> Boundaries:
        """Plane channel between walls y = 0, H; periodic x and z (drive it with f_expl)."""
        return cls(left=Periodic(), right=Periodic())


@dataclass
class StepReport:
    """Diagnostics of one `FluidSolver.step`."""

    #: sum |d eps/dt + div(eps U)| V_c / V_total [1/s] of the continuity equation as solved (with
    #: ``ddt_alpha=False`` the d eps/dt term is 0, as cfdemSolverPiso's default; facts 1.3 step 4)
    continuity_error: float
    continuity_net: float  #: the same, signed: sum (...) V_c / V_total [1/s]
    #: sum |(alpha - alpha_old)/dt + div(eps U)| V_c / V_total [1/s] whatever ``ddt_alpha`` is
    continuity_error_full: float = 0.0
    pressure_iterations: list[int] = field(default_factory=list)  #: CG iterations per corrector
    momentum_iterations: list[int] = field(default_factory=list)  #: BiCGStab iterations per component
    max_cfl: float = 0.0  #: max |U_face| dt / h
    amg_rebuilt: bool = False
    wall_time: float = 0.0
    incompatibility: float = 0.0  #: mean of the removed pressure-RHS part (closed boxes only) [1/s]


# ---------------------------------------------------------------------------------------------
# array helpers (axis `ax`; `per` = periodic along it)
def _mv(x: np.ndarray, ax: int) -> np.ndarray:
    return np.moveaxis(x, ax, 0)


def _interp(x: np.ndarray, ax: int, per: bool) -> np.ndarray:
    """Cell-like positions -> face-like positions (linear; zero-gradient at the ends)."""
    y = _mv(x, ax)
    if per:
        z = 0.5 * (y + np.roll(y, 1, axis=0))
    else:
        z = np.concatenate([y[:1], 0.5 * (y[1:] + y[:-1]), y[-1:]], axis=0)
    return np.moveaxis(z, 0, ax)


def _center(x: np.ndarray, ax: int, per: bool) -> np.ndarray:
    """Face-like positions -> cell-like positions (mean of the two faces)."""
    y = _mv(x, ax)
    z = 0.5 * (y + np.roll(y, -1, axis=0)) if per else 0.5 * (y[1:] + y[:-1])
    return np.moveaxis(z, 0, ax)


def _dface(x: np.ndarray, ax: int, per: bool) -> np.ndarray:
    """Differences cell-like -> face-like (right minus left); 0 on non-periodic end faces."""
    y = _mv(x, ax)
    if per:
        z = y - np.roll(y, 1, axis=0)
    else:
        zero = np.zeros_like(y[:1])
        z = np.concatenate([zero, y[1:] - y[:-1], zero], axis=0)
    return np.moveaxis(z, 0, ax)


def _dcell(x: np.ndarray, ax: int, per: bool) -> np.ndarray:
    """Differences face-like -> cell-like (right face minus left face)."""
    y = _mv(x, ax)
    z = np.roll(y, -1, axis=0) - y if per else y[1:] - y[:-1]
    return np.moveaxis(z, 0, ax)


def _d1(n: int, face_like: bool, per: bool) -> sp.csr_matrix:
    """1-D difference operator (rows: control-volume faces, columns: points).

    face_like points (n+1, or n if periodic) -> n cells between them;
    cell-like points (n) -> n+1 faces (n if periodic), end rows holding only the interior point.
    """
    if per:
        i = np.arange(n)
        if face_like:  # cell i between faces i, i+1
            rows, cols, vals = np.r_[i, i], np.r_[i, (i + 1) % n], np.r_[-np.ones(n), np.ones(n)]
        else:  # face i between cells i-1, i
            rows, cols, vals = np.r_[i, i], np.r_[(i - 1) % n, i], np.r_[-np.ones(n), np.ones(n)]
        return sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
    if face_like:
        i = np.arange(n)
        return sp.csr_matrix((np.r_[-np.ones(n), np.ones(n)], (np.r_[i, i], np.r_[i, i + 1])), shape=(n, n + 1))
    j = np.arange(1, n)
    rows = np.r_[0, j, j, n]
    cols = np.r_[0, j - 1, j, n - 1]
    vals = np.r_[1.0, -np.ones(n - 1), np.ones(n - 1), -1.0]
    return sp.csr_matrix((vals, (rows, cols)), shape=(n + 1, n))


def _kron3(mats: list[sp.spmatrix]) -> sp.csr_matrix:
    m = sp.kron(sp.kron(mats[0], mats[1]), mats[2], format="csr")
    m.sum_duplicates()
    m.eliminate_zeros()  # kron keeps the zeros of its blocks; _MomentumPattern needs true rows
    m.sort_indices()
    return m


def _along(d: int, op: sp.spmatrix, sizes: tuple[int, ...]) -> sp.csr_matrix:
    """3-D operator acting with `op` along axis d of a C-ordered array of shape `sizes`."""
    return _kron3([op if e == d else sp.identity(sizes[e], format="csr") for e in range(3)])


def _take_end(x: np.ndarray, ax: int, side: int) -> tuple:
    """Index tuple of the first (side 0) or last (side 1) slab of x along ax."""
    idx: list = [slice(None)] * x.ndim
    idx[ax] = 0 if side == 0 else x.shape[ax] - 1
    return tuple(idx)


def _limited_linear(r: np.ndarray) -> np.ndarray:
    return np.clip(2.0 * r, 0.0, 1.0)


class _Hierarchy:
    """AMG (or Jacobi) preconditioner that is rebuilt only when CG slows down."""

    def __init__(self, rebuild_iterations: int) -> None:
        self.rebuild_iterations = rebuild_iterations
        self.M = None
        self.last_iterations = 10**9

    def preconditioner(self, A: sp.csr_matrix) -> tuple[object, bool]:
        rebuilt = False
        if self.M is None or self.last_iterations > self.rebuild_iterations:
            if pyamg is not None:
                # pyamg's spectral-radius estimates draw from the global NumPy RNG: seed it for a
                # reproducible hierarchy, and hand the caller's RNG state back untouched
                state = np.random.get_state()
                np.random.seed(12345)
                try:
                    ml = pyamg.smoothed_aggregation_solver(A, symmetry="symmetric", max_coarse=50)
                finally:
                    np.random.set_state(state)
                self.M = ml.aspreconditioner(cycle="V")
            else:  # pragma: no cover
                self.M = sp.diags(1.0 / A.diagonal())
            rebuilt = True
        return self.M, rebuilt


class _MomentumPattern:
    """Fixed sparsity of one component's momentum matrix, filled from weight vectors by bincount.

    A = diag(w0) + sum_d (1/h) [D^T diag(w_gam) D + P_L^T diag(w_Fl) D + P_R^T diag(w_Fr) D]
    is linear in the weights, so each step's CSR data is one weighted bincount over precomputed
    (row, col, coefficient, weight-index) triplets instead of sparse products.
    """

    def __init__(self, n: int, terms: list[tuple[sp.csr_matrix, sp.csr_matrix]], bmask: np.ndarray) -> None:
        rows, cols, coef, widx = [np.arange(n)], [np.arange(n)], [np.ones(n)], [np.arange(n)]
        offset = n
        self.sizes = []
        for T, S in terms:  # entry (i, j) += T[f, i] * w_f * S[f, j]
            Tc = T.tocoo()
            S = S.tocsr()
            f, i, t = Tc.row, Tc.col, Tc.data
            for k in range(int(np.diff(S.indptr).max(initial=0))):  # rows of S: at most two entries
                pos = S.indptr[f] + k
                ok = pos < S.indptr[f + 1]
                pos = pos[ok]
                rows.append(i[ok])
                cols.append(S.indices[pos])
                coef.append(t[ok] * S.data[pos])
                widx.append(offset + f[ok])
            offset += T.shape[0]
            self.sizes.append(T.shape[0])
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        self.coef, self.widx = np.concatenate(coef), np.concatenate(widx)
        keys, self.slot = np.unique(rows.astype(np.int64) * n + cols, return_inverse=True)
        self.indices = (keys % n).astype(np.int32)
        r = keys // n
        self.indptr = np.searchsorted(r, np.arange(n + 1)).astype(np.int32)
        self.nnz = len(keys)
        self.n = n
        self.diag_slot = np.searchsorted(keys, np.arange(n, dtype=np.int64) * n + np.arange(n))
        self.keep = ~bmask[r]  # boundary rows become identity rows
        self.bdiag = self.diag_slot[bmask]

    def matrix(self, weights: np.ndarray) -> sp.csr_matrix:
        data = np.bincount(self.slot, weights=self.coef * weights[self.widx], minlength=self.nnz)
        data *= self.keep
        data[self.bdiag] = 1.0
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))

    def offdiag(self, A: sp.csr_matrix) -> sp.csr_matrix:
        data = A.data.copy()
        data[self.diag_slot] = 0.0
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))


# ---------------------------------------------------------------------------------------------
class FluidSolver:
    """Volume-averaged incompressible fluid (CFDEM model A) on a MAC grid; see module docstring.

    Parameters
    ----------
    shape: (nx, ny, nz) cells; h: cell edge [m]; nu: kinematic viscosity [m^2/s];
    rho: fluid density [kg/m^3]; dt: time step [s]; boundaries: `Boundaries`.
    convection: "limitedLinear" (default), "linear" or "upwind".
    n_correctors: PISO pressure correctors per step (cfdemSolverPiso tutorials: 4; pimpleFoam: 2).
    transpose: include div(eps nu dev2(T(grad U))) (explicit, facts 1.2).
    ddt_alpha: include d(eps)/dt in the pressure equation (see module docstring).
    p_rtol/p_atol: CG tolerance on the pressure residual ||r||_2 (units 1/s);
    u_rtol: BiCGStab relative tolerance of the momentum predictor.

    State: ``uf[c]`` face velocities (interstitial) of component c, ``p`` kinematic pressure,
    ``t`` time. ``u`` is the cell-centred (nx, ny, nz, 3) velocity for coupling.
    """

    def __init__(
        self,
        shape: tuple[int, int, int],
        h: float,
        nu: float,
        rho: float,
        dt: float,
        boundaries: Boundaries | None = None,
        *,
        convection: str = "limitedLinear",
        n_correctors: int = 2,
        transpose: bool = True,
        ddt_alpha: bool = True,
        p_rtol: float = 1e-10,
        p_atol: float = 1e-13,
        u_rtol: float = 1e-12,
        amg_rebuild_iterations: int = 12,
    ) -> None:
        if convection not in ("linear", "upwind", "limitedLinear"):
            raise ValueError(f"unknown convection scheme {convection!r}")
        self.N = tuple(int(n) for n in shape)
        if len(self.N) != 3 or min(self.N) < 1:
            raise ValueError("shape must be three positive cell counts")
        self.h, self.nu, self.rho, self.dt = float(h), float(nu), float(rho), float(dt)
        self.bc = boundaries or Boundaries()
        self.per = tuple(self.bc.periodic(d) for d in range(3))
        for d in range(3):
            if not self.per[d] and self.N[d] < 2:
                raise ValueError("non-periodic directions need at least 2 cells")
        self.convection = convection
        self.n_correctors = int(n_correctors)
        self.transpose = transpose
        self.ddt_alpha = ddt_alpha
        self.p_rtol, self.p_atol, self.u_rtol = p_rtol, p_atol, u_rtol
        self.t = 0.0

        N, per = self.N, self.per
        #: face-grid shape of component c
        self.F = [tuple(N[e] + (1 if (e == c and not per[c]) else 0) for e in range(3)) for c in range(3)]
        self.n_cells = int(np.prod(N))
        # pressure difference operators: cells -> d-faces
        self.Dp = [_along(d, _d1(N[d], False, per[d]), N) for d in range(3)]
        self.DpT = [m.T.tocsr() for m in self.Dp]
        # momentum operators per component c and direction d
        self.D, self.DT, self.PLT, self.PRT = {}, {}, {}, {}
        for c in range(3):
            for d in range(3):
                Dm = _along(d, _d1(self.F[c][d] if d != c else N[d], d == c, per[d]), self.F[c])
                self.D[c, d] = Dm
                self.DT[c, d] = Dm.T.tocsr()
                self.PLT[c, d] = (Dm < 0).astype(float).T.tocsr()
                self.PRT[c, d] = (Dm > 0).astype(float).T.tocsr()
        # boundary (identity) rows of each component's matrix
        self.bmask = []
        for c in range(3):
            m = np.zeros(self.F[c], dtype=bool)
            if not per[c]:
                m[_take_end(m, c, 0)] = True
                m[_take_end(m, c, 1)] = True
            self.bmask.append(m.ravel())
        self._pattern = [
            _MomentumPattern(
                int(np.prod(self.F[c])),
                [(T, self.D[c, d]) for d in range(3) for T in (self.D[c, d], self.PLT[c, d].T, self.PRT[c, d].T)],
                self.bmask[c],
            )
            for c in range(3)
        ]
        self.singular = not any(isinstance(self.bc.face(d, s), Outlet) for d in range(3) for s in (0, 1))
        self._amg = _Hierarchy(amg_rebuild_iterations)

        self.uf = [np.zeros(self.F[c]) for c in range(3)]
        self.p = np.zeros(N)
        self.alpha = np.ones(N)
        self.ksl = np.zeros(N)
        self.us = np.zeros(N + (3,))
        self._apply_boundary_values(self.uf)
        self.last_report: StepReport | None = None

    # ---------------------------------------------------------------- geometry / fields
    @property
    def shape(self) -> tuple[int, int, int]:
        return self.N  # type: ignore[return-value]

    def cell_centres(self) -> np.ndarray:
        """(n, 3) cell centres in C order of the (nx, ny, nz) arrays (use .reshape(nx, ny, nz, 3))."""
        ax = [(np.arange(n) + 0.5) * self.h for n in self.N]
        X, Y, Z = np.meshgrid(*ax, indexing="ij")
        return np.stack([X, Y, Z], axis=-1).reshape(-1, 3)

    @property
    def u(self) -> np.ndarray:
        """Cell-centred interstitial velocity (nx, ny, nz, 3): mean of the two faces."""
        return np.stack([_center(self.uf[c], c, self.per[c]) for c in range(3)], axis=-1)

    def set_velocity(self, u_cell: np.ndarray) -> None:
        """Initialise the face velocities by interpolating a cell-centred (nx, ny, nz, 3) field."""
        for c in range(3):
            self.uf[c] = _interp(np.asarray(u_cell, float)[..., c], c, self.per[c])
        self._apply_boundary_values(self.uf)

    def set_boundaries(self, boundaries: Boundaries) -> None:
        """Change boundary values (e.g. ramp an inlet); the BC kinds and periodicity must stay."""
        for d in range(3):
            for s in (0, 1):
                if type(boundaries.face(d, s)) is not type(self.bc.face(d, s)):
                    raise ValueError("set_boundaries may change values only, not BC kinds")
        self.bc = boundaries
        self._apply_boundary_values(self.uf)

    def face_alpha(self, alpha: np.ndarray, c: int) -> np.ndarray:
        """Voidfraction on the c-faces (linear; zero-gradient ends; inlet faces get Inlet.alpha)."""
        a = _interp(alpha, c, self.per[c])
        if not self.per[c]:
            for s in (0, 1):
                bc = self.bc.face(c, s)
                if isinstance(bc, Inlet):
                    a[_take_end(a, c, s)] = bc.alpha
        return a

    def _apply_boundary_values(self, uf: list[np.ndarray]) -> None:
        """Normal velocity on wall/inlet faces (outlet faces keep their current value)."""
        for c in range(3):
            if self.per[c]:
                continue
            for s in (0, 1):
                bc = self.bc.face(c, s)
                if isinstance(bc, Wall):
                    uf[c][_take_end(uf[c], c, s)] = 0.0
                elif isinstance(bc, Inlet):
                    uf[c][_take_end(uf[c], c, s)] = bc.velocity[c]

    # ---------------------------------------------------------------- the step
    def step(
        self,
        alpha: np.ndarray | None = None,
        alpha_old: np.ndarray | None = None,
        ksl: np.ndarray | None = None,
        us: np.ndarray | None = None,
        f_expl: np.ndarray | None = None,
    ) -> StepReport:
        """Advance by dt. alpha, alpha_old, ksl: (nx, ny, nz); us, f_expl: (nx, ny, nz, 3).

        Defaults: alpha = 1, alpha_old = alpha (no d eps/dt), ksl = 0, us = 0, f_expl = 0.
        Returns a `StepReport` (also kept as ``last_report``).
        """
        with _single_thread_blas():
            return self._step(alpha, alpha_old, ksl, us, f_expl)

    def _step(
        self,
        alpha: np.ndarray | None = None,
        alpha_old: np.ndarray | None = None,
        ksl: np.ndarray | None = None,
        us: np.ndarray | None = None,
        f_expl: np.ndarray | None = None,
    ) -> StepReport:
        """Advance by dt. alpha, alpha_old, ksl: (nx, ny, nz); us, f_expl: (nx, ny, nz, 3).

        Defaults: alpha = 1, alpha_old = alpha (no d eps/dt), ksl = 0, us = 0, f_expl = 0.
        """
        t0 = time.perf_counter()
        N, per, h, dt, nu, rho = self.N, self.per, self.h, self.dt, self.nu, self.rho
        alpha = np.ones(N) if alpha is None else np.asarray(alpha, float).reshape(N)
        alpha_old = alpha if alpha_old is None else np.asarray(alpha_old, float).reshape(N)
        ksl = np.zeros(N) if ksl is None else np.asarray(ksl, float).reshape(N)
        us = np.zeros(N + (3,)) if us is None else np.asarray(us, float).reshape(N + (3,))
        f_expl = np.zeros(N + (3,)) if f_expl is None else np.asarray(f_expl, float).reshape(N + (3,))
        self.alpha, self.ksl, self.us = alpha, ksl, us
        report = StepReport(0.0, 0.0)
        ddt_eps = (alpha - alpha_old) / dt if self.ddt_alpha else np.zeros(N)

        u_old = [x.copy() for x in self.uf]
        eps_f = [self.face_alpha(alpha, c) for c in range(3)]
        # convecting flux (superficial, per unit area): new eps_f times old interstitial U_f (facts 1.1 step 5)
        q_conv = [eps_f[c] * u_old[c] for c in range(3)]
        if self.transpose:
            tr = self._transpose_term(alpha, u_old)

        # ---- momentum matrices
        A, b = [], []
        for c in range(3):
            epsold_f = self.face_alpha(alpha_old, c)
            kf = _interp(ksl, c, per[c]) / rho
            diag = epsold_f / dt + kf
            rhs = (
                epsold_f * u_old[c] / dt
                + kf * _interp(us[..., c], c, per[c])
                + _interp(f_expl[..., c], c, per[c]) / rho
            )
            if self.transpose:
                rhs = rhs + tr[c]
            rhs = rhs.ravel()
            weights = [diag.ravel()]
            for d in range(3):
                Dm = self.D[c, d]
                if d == c:
                    F = _center(q_conv[c], c, per[c])
                    gam = alpha * nu / h
                    g = np.zeros(F.shape)
                    bnd = []
                else:
                    F = _interp(q_conv[d], c, per[c])
                    gam = _interp(_interp(alpha, c, per[c]), d, per[d]) * nu / h
                    g = np.zeros(F.shape)
                    bnd = [] if per[d] else [0, 1]
                wL = np.full(F.shape, 0.5)
                wR = np.full(F.shape, 0.5)
                if self.convection != "linear":
                    wL = (F < 0).astype(float)
                    wR = (F > 0).astype(float)
                for s in bnd:
                    ix = _take_end(F, d, s)
                    bc = self.bc.face(d, s)
                    if isinstance(bc, Outlet):
                        F[ix] = 0.0
                        gam[ix] = 0.0
                    else:
                        ub = bc.velocity[c]  # Wall or Inlet
                        gam[ix] *= 2.0  # half-cell distance to the boundary face
                        g[ix] = -ub if s == 0 else ub
                        (wR if s == 0 else wL)[ix] = 1.0  # Dirichlet face value
                gam_r, Fl, Fr, g_r = gam.ravel(), (F * wL).ravel(), (F * wR).ravel(), g.ravel()
                weights += [gam_r / h, Fl / h, Fr / h]
                rhs -= (self.DT[c, d] @ (gam_r * g_r) + self.PLT[c, d] @ (Fl * g_r) + self.PRT[c, d] @ (Fr * g_r)) / h
                if self.convection == "limitedLinear":
                    rhs += self._deferred_correction(Dm, u_old[c].ravel(), g_r, F, d, per[d]) / h
            bm = self.bmask[c]
            Ac = self._pattern[c].matrix(np.concatenate(weights))
            rhs[bm] = u_old[c].ravel()[bm]
            A.append(Ac)
            b.append(rhs)

        # ---- predictor with the old pressure
        u = []
        for c in range(3):
            gp = self._grad_p_faces(self.p, c).ravel()
            rhs = b[c] - eps_f[c].ravel() * gp
            rhs[self.bmask[c]] = b[c][self.bmask[c]]
            uc, it = self._solve_momentum(A[c], rhs, self.uf[c].ravel())
            report.momentum_iterations.append(it)
            u.append(uc)

        # ---- PISO correctors
        aP = [A[c].diagonal() for c in range(3)]
        rA = [1.0 / aP[c] for c in range(3)]
        O = [self._pattern[c].offdiag(A[c]) for c in range(3)]
        rA_f = [rA[c].reshape(self.F[c]).copy() for c in range(3)]
        for c in range(3):  # outlet faces: rA of the adjacent interior face (zero-gradient)
            if per[c]:
                continue
            for s in (0, 1):
                if isinstance(self.bc.face(c, s), Outlet):
                    rA_f[c][_take_end(rA_f[c], c, s)] = rA_f[c][self._inner_index(c, s)]
        K, gpb, couple = [], [], []
        for d in range(3):
            Kd = eps_f[d] ** 2 * rA_f[d] / h
            gd = np.zeros(self.F[d])
            cm = np.ones(self.F[d], dtype=bool)
            if not per[d]:
                for s in (0, 1):
                    ix = _take_end(Kd, d, s)
                    bc = self.bc.face(d, s)
                    if isinstance(bc, Outlet):
                        Kd[ix] *= 2.0
                        gd[ix] = -bc.p if s == 0 else bc.p
                    else:
                        Kd[ix] = 0.0
                        cm[ix] = False
            K.append(Kd.ravel())
            gpb.append(gd.ravel())
            couple.append(cm.ravel())
        Ap = (
            sum(
                (self.DpT[d] @ sp.diags(K[d]) @ self.Dp[d] for d in range(3)),
                sp.csr_matrix((self.n_cells, self.n_cells)),
            )
            / h
        )
        Ap = Ap.tocsr()
        if self.singular:  # no Dirichlet p anywhere: reference cell 0 as OpenFOAM's setReference does
            Ap = (Ap + sp.csr_matrix(([Ap[0, 0]], ([0], [0])), shape=Ap.shape)).tocsr()
        rhs_bc = -sum(self.DpT[d] @ (K[d] * gpb[d]) for d in range(3)) / h
        M, report.amg_rebuilt = self._amg.preconditioner(Ap)
        p = self.p.ravel().copy()
        for _ in range(self.n_correctors):
            hbya = []
            for c in range(3):
                hc = (b[c] - O[c] @ u[c]) / aP[c]
                hc = hc.reshape(self.F[c])
                if not per[c]:
                    for s in (0, 1):
                        if isinstance(self.bc.face(c, s), Outlet):
                            hc[_take_end(hc, c, s)] = hc[self._inner_index(c, s)]
                hbya.append(hc)
            divq = sum(self.DpT[d] @ (eps_f[d] * hbya[d]).ravel() for d in range(3)) * (-1.0 / h)
            rhs_p = -divq - ddt_eps.ravel() + rhs_bc
            if self.singular:
                mean = rhs_p.mean()
                report.incompatibility = float(mean)
                rhs_p = rhs_p - mean
            p, it = self._solve_pressure(Ap, rhs_p, p, M)
            report.pressure_iterations.append(it)
            u = []
            for c in range(3):
                gradp = (self.Dp[c] @ p + gpb[c]) * (K[c] / (eps_f[c].ravel() ** 2 * rA_f[c].ravel() + 1e-300))
                # K / (eps^2 rA) = 1/Delta on coupled faces, 0 on wall/inlet faces
                uc = hbya[c].ravel() - rA_f[c].ravel() * eps_f[c].ravel() * gradp
                uc = np.where(couple[c], uc, hbya[c].ravel())
                u.append(uc)
        self.p = p.reshape(N)
        self.uf = [u[c].reshape(self.F[c]) for c in range(3)]
        self._apply_boundary_values(self.uf)
        self.t += dt

        # ---- diagnostics
        q = [self.face_alpha(alpha, c) * self.uf[c] for c in range(3)]
        cont = ddt_eps + sum(_dcell(q[c], c, per[c]) for c in range(3)) / h
        report.continuity_error = float(np.abs(cont).mean())
        report.continuity_net = float(cont.mean())
        report.continuity_error_full = float(np.abs(cont - ddt_eps + (alpha - alpha_old) / dt).mean())
        report.max_cfl = float(max(np.abs(x).max() for x in self.uf) * dt / h)
        report.wall_time = time.perf_counter() - t0
        self.last_report = report
        return report

    # ---------------------------------------------------------------- pieces
    def _inner_index(self, c: int, s: int) -> tuple:
        idx: list = [slice(None)] * 3
        idx[c] = 1 if s == 0 else self.F[c][c] - 2
        return tuple(idx)

    def _grad_p_faces(self, p: np.ndarray, c: int) -> np.ndarray:
        """grad_c p on the c-faces (interior faces; 0 on non-periodic end faces)."""
        return _dface(p.reshape(self.N), c, self.per[c]) / self.h

    def _deferred_correction(self, Dm, u: np.ndarray, g: np.ndarray, F: np.ndarray, d: int, per: bool) -> np.ndarray:
        """D^T (F * (u_f^limitedLinear - u_f^upwind)) with the old velocity (see module docstring)."""
        delta = (Dm @ u + g).reshape(F.shape)  # u_R - u_L on each CV face
        y = _mv(delta, d)
        if per:
            dm, dp = np.roll(y, 1, axis=0), np.roll(y, -1, axis=0)
        else:
            zero = np.zeros_like(y[:1])
            dm = np.concatenate([zero, y[:-1]], axis=0)
            dp = np.concatenate([y[1:], zero], axis=0)
        dm, dp = np.moveaxis(dm, 0, d), np.moveaxis(dp, 0, d)
        upstream = np.where(F > 0, dm, dp)
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(np.abs(delta) > 1e-300, upstream / np.where(delta == 0, 1.0, delta), 0.0)
        corr = 0.5 * _limited_linear(r) * np.sign(F) * delta
        if not per:  # boundary CV faces carry Dirichlet values: no correction there
            for s in (0, 1):
                corr[_take_end(corr, d, s)] = 0.0
        return Dm.T @ (F * corr).ravel()

    def _transpose_term(self, alpha: np.ndarray, uf: list[np.ndarray]) -> list[np.ndarray]:
        """div(eps nu dev2(T(grad U))) on each component's faces (explicit, old U)."""
        per, h, nu = self.per, self.h, self.nu
        divu = sum(_dcell(uf[d], d, per[d]) for d in range(3)) / h
        out = []
        for c in range(3):
            s_cc = alpha * nu * (_dcell(uf[c], c, per[c]) / h - (2.0 / 3.0) * divu)
            term = _dface(s_cc, c, per[c]) / h
            for d in range(3):
                if d == c:
                    continue
                e = _interp(_interp(alpha, c, per[c]), d, per[d]) * nu * _dface(uf[d], c, per[c]) / h
                term = term + _dcell(e, d, per[d]) / h
            out.append(term)
        return out

    def _solve_momentum(self, A: sp.csr_matrix, b: np.ndarray, x0: np.ndarray) -> tuple[np.ndarray, int]:
        count = [0]

        def cb(_x):
            count[0] += 1

        Minv = sp.diags(1.0 / A.diagonal())
        bn = np.linalg.norm(b)
        x, info = spla.bicgstab(
            A, b, x0=x0, rtol=self.u_rtol, atol=self.u_rtol * 1e-3 * (bn + 1e-300), M=Minv, maxiter=500, callback=cb
        )
        if info != 0:
            x = spla.spsolve(A.tocsc(), b)
        return x, count[0]

    def _solve_pressure(self, A, b, x0, M) -> tuple[np.ndarray, int]:
        count = [0]

        def cb(_x):
            count[0] += 1

        x, info = spla.cg(A, b, x0=x0, rtol=self.p_rtol, atol=self.p_atol, M=M, maxiter=1000, callback=cb)
        self._amg.last_iterations = count[0]
        if info != 0:  # retry with a fresh hierarchy
            self._amg.last_iterations = 10**9
            M, _ = self._amg.preconditioner(A)
            count[0] = 0
            x, info = spla.cg(A, b, x0=x, rtol=self.p_rtol, atol=self.p_atol, M=M, maxiter=2000, callback=cb)
        return x, count[0]

    # ---------------------------------------------------------------- coupling fields
    def _cell_bvalues(self, x: np.ndarray, d: int, kind: str) -> tuple[np.ndarray, np.ndarray]:
        """Boundary-face values of cell field x along d (for Gauss-linear gradients)."""
        lo, hi = x[_take_end(x, d, 0)], x[_take_end(x, d, 1)]
        out = []
        for s, inner in ((0, lo), (1, hi)):
            bc = self.bc.face(d, s)
            if kind == "p" and isinstance(bc, Outlet):
                out.append(np.full_like(inner, bc.p))
            else:
                out.append(inner)
        return out[0], out[1]

    def grad_p(self, walls: str = "zeroGradient") -> np.ndarray:
        """Gauss-linear cell gradient of the kinematic pressure, (nx, ny, nz, 3) [m/s^2].

        gradPForce (facts 2.3): F = -V_p * rho * grad_p (model A).
        ``walls="zeroGradient"`` is OpenFOAM's fvc::grad with cfdemSolverPiso's zeroGradient p on
        walls/inlets (the boundary face takes the cell value, which halves the gradient in the
        wall-adjacent cells); ``"extrapolate"`` gives wall-adjacent cells the gradient of their
        interior face instead (what the fluid momentum there actually sees).
        """
        if walls not in ("zeroGradient", "extrapolate"):
            raise ValueError(walls)
        out = np.zeros(self.N + (3,))
        for d in range(3):
            if self.per[d]:
                pf = _interp(self.p, d, True)  # face i between cells i-1, i
                out[..., d] = _dcell(pf, d, True) / self.h
            else:
                pf = _interp(self.p, d, False)
                lo, hi = self._cell_bvalues(self.p, d, "p")
                pf[_take_end(pf, d, 0)] = lo
                pf[_take_end(pf, d, 1)] = hi
                g = _dcell(pf, d, False) / self.h
                if walls == "extrapolate":
                    gf = _dface(self.p, d, False) / self.h  # interior face gradients
                    for s in (0, 1):
                        if not isinstance(self.bc.face(d, s), Outlet):
                            ix = _take_end(g, d, s)
                            g[ix] = gf[self._inner_index(d, s)]
                out[..., d] = g
        return out

    def div_tau(self) -> np.ndarray:
        """div(tau) at cell centres, tau = rho nu [grad U + dev(T(grad U))], (nx, ny, nz, 3) [N/m^3].

        viscForce (facts 2.3): F = V_p * div_tau. Computed as rho nu [lap U + (2/3) grad(div U)]
        with the MAC divergence and wall/inlet values as Dirichlet data.
        """
        N, per, h = self.N, self.per, self.h
        U = self.u
        lap = np.zeros(N + (3,))
        for c in range(3):
            for d in range(3):
                x = U[..., c]
                y = _mv(x, d)
                if per[d]:
                    lo, hi = np.roll(y, 1, axis=0), np.roll(y, -1, axis=0)
                else:
                    gl, gh = y[:1].copy(), y[-1:].copy()  # zero-gradient ghosts (outlet)
                    for s, ghost in ((0, gl), (1, gh)):
                        bc = self.bc.face(d, s)
                        inner = y[:1] if s == 0 else y[-1:]
                        if isinstance(bc, (Wall, Inlet)):
                            ghost[...] = 2.0 * bc.velocity[c] - inner
                    lo = np.concatenate([gl, y[:-1]], axis=0)
                    hi = np.concatenate([y[1:], gh], axis=0)
                lap[..., c] += np.moveaxis(lo + hi - 2.0 * y, 0, d) / h**2
        divu = sum(_dcell(self.uf[d], d, per[d]) for d in range(3)) / h
        gdiv = np.zeros(N + (3,))
        for d in range(3):
            gdiv[..., d] = _dcell(_interp(divu, d, per[d]), d, per[d]) / h
        return self.rho * self.nu * (lap + (2.0 / 3.0) * gdiv)

    # ---------------------------------------------------------------- OpenFOAM output
    def write_openfoam(self, time_dir: Path | str, write_rho: bool = True) -> list[Path]:
        """Write U, p, voidfraction, Us, Ksl (and rho) as OpenFOAM ASCII volFields into time_dir.

        Cells are listed in blockMesh order (x fastest, then y, then z); boundaryField entries
        follow the `Boundaries` (patch names left/right/bottom/top/front/back). p is kinematic
        ([0 2 -2], as cfdemSolverPiso, facts 1.5).
        """
        time_dir = Path(time_dir)
        time_dir.mkdir(parents=True, exist_ok=True)
        U = self.u
        fields = [
            ("U", "volVectorField", "[0 1 -1 0 0 0 0]", U),
            ("p", "volScalarField", "[0 2 -2 0 0 0 0]", self.p),
            ("voidfraction", "volScalarField", "[0 0 0 0 0 0 0]", self.alpha),
            ("Us", "volVectorField", "[0 1 -1 0 0 0 0]", self.us),
            ("Ksl", "volScalarField", "[1 -3 -1 0 0 0 0]", self.ksl),
        ]
        if write_rho:
            fields.append(("rho", "volScalarField", "[1 -3 0 0 0 0 0]", np.full(self.N, self.rho)))
        written = []
        for name, cls, dims, data in fields:
            path = time_dir / name
            path.write_text(self._foam_field_text(name, cls, dims, np.asarray(data), time_dir.name))
            written.append(path)
        return written

    def _foam_field_text(self, name: str, cls: str, dims: str, data: np.ndarray, location: str) -> str:
        vector = cls == "volVectorField"
        n = self.n_cells
        if vector:
            flat = data.reshape(self.N + (3,)).transpose(2, 1, 0, 3).reshape(n, 3)  # x fastest
            body = "\n".join(f"({a:.10g} {b:.10g} {c:.10g})" for a, b, c in flat)
            internal = f"nonuniform List<vector>\n{n}\n(\n{body}\n)\n"
        else:
            flat = data.reshape(self.N).transpose(2, 1, 0).reshape(n)
            body = "\n".join(f"{v:.10g}" for v in flat)
            internal = f"nonuniform List<scalar>\n{n}\n(\n{body}\n)\n"
        lines = []
        for d in range(3):
            for s in (0, 1):
                patch = PATCH_NAMES[d][s]
                lines.append(f"    {patch}\n    {{\n{self._patch_entry(name, vector, self.bc.face(d, s))}    }}")
        return (
            "FoamFile\n{\n    version     2.0;\n    format      ascii;\n"
            f'    class       {cls};\n    location    "{location}";\n    object      {name};\n}}\n'
            "// written by cfdem_collapse.coupler.fluid\n\n"
            f"dimensions      {dims};\n\ninternalField   {internal};\n\nboundaryField\n{{\n"
            + "\n".join(lines)
            + "\n}\n"
        )

    def _patch_entry(self, name: str, vector: bool, bc: BC) -> str:
        ind = "        "
        if isinstance(bc, Periodic):
            return f"{ind}type            cyclic;\n"
        if name == "U":
            if isinstance(bc, (Wall, Inlet)):
                v = bc.velocity
                return f"{ind}type            fixedValue;\n{ind}value           uniform ({v[0]:.10g} {v[1]:.10g} {v[2]:.10g});\n"
            return f"{ind}type            zeroGradient;\n"
        if name == "p" and isinstance(bc, Outlet):
            return f"{ind}type            fixedValue;\n{ind}value           uniform {bc.p:.10g};\n"
        if name == "voidfraction" and isinstance(bc, Inlet):
            return f"{ind}type            fixedValue;\n{ind}value           uniform {bc.alpha:.10g};\n"
        return f"{ind}type            zeroGradient;\n"


def blockmesh_dict(shape: tuple[int, int, int], h: float, boundaries: Boundaries | None = None) -> str:
    """system/blockMeshDict for the solver's box (one block; patch types from `boundaries`)."""
    bc = boundaries or Boundaries()
    nx, ny, nz = shape
    L, H, W = nx * h, ny * h, nz * h
    verts = [(0, 0, 0), (L, 0, 0), (L, H, 0), (0, H, 0), (0, 0, W), (L, 0, W), (L, H, W), (0, H, W)]
    faces = {
        "left": "(0 4 7 3)", "right": "(2 6 5 1)", "bottom": "(1 5 4 0)",
        "top": "(3 7 6 2)", "front": "(0 3 2 1)", "back": "(4 5 6 7)",
    }  # fmt: skip
    parts = []
    for d in range(3):
        for s in (0, 1):
            name = PATCH_NAMES[d][s]
            kind = bc.face(d, s)
            if isinstance(kind, Periodic):
                extra = f"        type cyclic;\n        neighbourPatch {PATCH_NAMES[d][1 - s]};\n"
            elif isinstance(kind, Wall):
                extra = "        type wall;\n"
            else:
                extra = "        type patch;\n"
            parts.append(f"    {name}\n    {{\n{extra}        faces ({faces[name]});\n    }}")
    vtxt = "\n".join(f"    ({x:.12g} {y:.12g} {z:.12g})" for x, y, z in verts)
    return (
        "FoamFile\n{\n    version     2.0;\n    format      ascii;\n    class       dictionary;\n"
        "    object      blockMeshDict;\n}\n\n"
        f"vertices\n(\n{vtxt}\n);\n\n"
        f"blocks\n(\n    hex (0 1 2 3 4 5 6 7) ({nx} {ny} {nz}) simpleGrading (1 1 1)\n);\n\n"
        "edges\n(\n);\n\nboundary\n(\n" + "\n".join(parts) + "\n);\n\nmergePatchPairs\n(\n);\n"
    )
