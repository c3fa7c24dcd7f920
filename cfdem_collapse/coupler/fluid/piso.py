"""`PisoSolver`: one PISO step of cfdemSolverPiso (model A or B) on the staggered grid; see the package docstring.

The solver works in the order of its arrays' axes, whatever they are in the box: `solver.FluidSolver` runs
it on the box's axes reversed, (z, y, x), so that the kernels' innermost loop runs along x, the long axis.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from cfdem_collapse.scene.definition import ModelType

from . import grid, kernels
from .boundaries import Boundaries, Inlet, Outlet, Wall
from .controls import TIGHT, SolverControls
from .pressure import PressureSolver

__all__ = ["MAX_JACOBI_SWEEPS", "PisoSolver", "SCHEMES", "StepReport"]

#: Convection schemes by name (fvSchemes div(phi,U)).
SCHEMES = {"linear": kernels.LINEAR, "upwind": kernels.UPWIND, "limitedLinear": kernels.LIMITED_LINEAR}
#: Jacobi sweeps of the momentum predictor before it falls back to BiCGStab.
MAX_JACOBI_SWEEPS = 30


@dataclass
class StepReport:
    """Diagnostics of one `PisoSolver.step`."""

    #: sum |d eps/dt + div(eps U)| V_c / V_total [1/s] of the continuity equation as solved (with
    #: ``ddt_alpha=False`` the d eps/dt term is 0, as cfdemSolverPiso's default)
    continuity_error: float
    continuity_net: float  #: the same, signed: sum (...) V_c / V_total [1/s]
    #: sum |(alpha - alpha_old)/dt + div(eps U)| V_c / V_total [1/s] whatever ``ddt_alpha`` is
    continuity_error_full: float = 0.0
    ddt_eps_mean: float = 0.0  #: sum |d eps/dt as solved| V_c / V_total [1/s]: the scale of continuity_error
    pressure_iterations: list[int] = field(default_factory=list)  #: CG iterations per corrector
    momentum_iterations: list[int] = field(
        default_factory=list
    )  #: Jacobi sweeps (or BiCGStab iterations) per component
    max_cfl: float = 0.0  #: max |U_face| dt / h
    wall_time: float = 0.0  #: [s] of the whole step
    momentum_time: float = 0.0  #: [s] assembling and solving the momentum predictor
    pressure_time: float = 0.0  #: [s] in the pressure solves (CG and its multigrid set-up)
    corrector_time: float = 0.0  #: [s] in the rest of the correctors (HbyA, right-hand sides, U update)
    incompatibility: float = 0.0  #: mean of the removed pressure-RHS part (closed boxes only) [1/s]


class PisoSolver:
    """Volume-averaged incompressible fluid (CFDEM model A or B) on a MAC grid; see the package docstring.

    Axis d of its arrays is axis d of `boundaries` (and velocity component d): a box given in another
    order of axes is solved here after permuting its arrays, faces and components (`solver.FluidSolver`).

    Parameters
    ----------
    shape: (nx, ny, nz) cells; h: cell edge [m]; nu: kinematic viscosity [m^2/s];
    rho: fluid density [kg/m^3]; dt: time step [s]; boundaries: `Boundaries`.
    convection: "limitedLinear" (default), "linear" or "upwind".
    transpose: include div(e nu dev2(T(grad U))) (explicit; e as in the viscous term below).
    ddt_alpha: include d(eps)/dt = (alpha - alpha_old) / dt in the pressure equation (CFDEM's
    useDDTvoidfraction b); `step`'s ``ddt_eps`` gives another (``a``).
    controls: when the pressure and momentum solves stop, and the PISO correctors per step
    (`controls.SolverControls`; a case's from its system/fvSolution, `controls.from_fv_solution`).
    model_type: couplingProperties' modelType, "A" (-eps grad p in the momentum equation, the viscous
    stress div(eps nu grad U)) or "B" (-grad p, div(nu grad U)): cfdemSolverPiso.C's UEqn, pressure
    equation and corrector, with cfdemCloud.C's voidfractionNuEff (eps nu under A, nu under B).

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
        transpose: bool = True,
        ddt_alpha: bool = True,
        controls: SolverControls = TIGHT,
        model_type: ModelType | str = ModelType.A,
    ) -> None:
        if convection not in SCHEMES:
            raise ValueError(f"convection={convection!r}: not one of {sorted(SCHEMES)}")
        self.model_type = ModelType(model_type)  # ValueError for a word that is not a model type
        self.N: tuple[int, int, int] = tuple(int(n) for n in shape)  # type: ignore[assignment]
        if len(self.N) != 3 or min(self.N) < 1:
            raise ValueError(f"shape={shape}: must be three positive cell counts")
        self.h, self.nu, self.rho, self.dt = float(h), float(nu), float(rho), float(dt)
        self.bc = boundaries or Boundaries()
        self.per: tuple[bool, bool, bool] = (self.bc.periodic(0), self.bc.periodic(1), self.bc.periodic(2))
        for d in range(3):
            if not self.per[d] and self.N[d] < 2:
                raise ValueError(f"shape={shape}: non-periodic axis {d} needs at least 2 cells")
        self.convection = convection
        self.controls = controls
        self.transpose = transpose
        self.ddt_alpha = ddt_alpha
        self.t = 0.0
        self.n_cells = int(np.prod(self.N))
        #: face-grid shape of component c
        self.F = grid.face_shapes(self.N, self.per)
        self.singular = not self.bc.has_outlet
        self._grid = self._grid_info()

        N, F = self.N, self.F
        faces = lambda: [np.zeros(F[c]) for c in range(3)]  # noqa: E731
        self.uf = faces()
        self.p = np.zeros(N)
        self.alpha = np.ones(N)
        self.ksl = np.zeros(N)
        self.us = np.zeros(N + (3,))
        # work arrays of a step (face fields per component, cell fields)
        self._eps, self._eps_old, self._drag, self._source, self._flux = faces(), faces(), faces(), faces(), faces()
        self._b, self._rhs, self._u, self._hbya, self._rA, self._w, self._q = (faces() for _ in range(7))
        self._residual = faces()
        #: the voidfraction the pressure gradient carries on the c-faces: eps_f (model A), 1 (model B)
        self._pressure_eps = self._eps if model_type == "A" else [np.ones(F[c]) for c in range(3)]
        self._stencils = [kernels.new_stencil(F[c], self._grid.periodic) for c in range(3)]
        self._alpha_face = faces()  # alpha on the c-faces, zero gradient (no inlet value)
        #: (F, gamma, T) on the momentum CV faces of component c along d, and the cell-edge alpha
        self._cv = [[tuple(np.zeros(self._cv_shape(c, d)) for _ in range(3)) for d in range(3)] for c in range(3)]
        self._edge = [[np.zeros(self._cv_shape(c, d)) for d in range(3)] for c in range(3)]
        #: add_direction's array arguments per (c, d): views with axis d first (built once)
        self._direction_views = [
            [
                tuple(np.moveaxis(x, d, 0) for x in (*self._cv[c][d], self.uf[c], S.diag, S.lower[d], S.upper[d], b))
                for d in range(3)
            ]
            for c, (S, b) in enumerate(zip(self._stencils, self._b, strict=True))
        ]
        self._scratch = np.zeros(N)
        self._divergence = np.zeros(N)  # div U^n times h, of the transpose term
        self._cell_work = (np.zeros(N), np.zeros(N))  # cell fields of `_cv_terms`
        self._ksl_us = np.zeros(N)  # Ksl Us_c of the component being assembled
        self._rhs_p, self._cont, self._zero = np.zeros(N), np.zeros(N), np.zeros(N)
        self._ones = np.ones(N)  # the viscous term's voidfraction under model B
        self._pressure = PressureSolver(N, self._grid.periodic)
        #: the first corrector's pressure of the step before last and of the last step (initial guesses)
        self._p_first: tuple[np.ndarray | None, np.ndarray | None] = (None, None)
        self._apply_boundary_values(self.uf)
        self.last_report: StepReport | None = None

    def _cv_shape(self, c: int, d: int) -> tuple[int, ...]:
        """Shape of the momentum CV faces of component c along d (face j between unknowns j - 1 and j)."""
        n = self.F[c][d] + (0 if self.per[d] else 1)
        return tuple(n if e == d else self.F[c][e] for e in range(3))

    def flux_divergence(self, flux: np.ndarray) -> np.ndarray:
        """div j per cell [1/s] of a cell-centred volume flux j (nx, ny, nz, 3) [m/s].

        j goes to the faces linearly (the mean of the two cells), and nothing through a wall:
        fvc::div(Us*(1 - voidfraction)) of cfdemCloud.C's ``useDDTvoidfraction a`` on this grid.
        """
        out = np.zeros(self.N)
        for d in range(3):
            f = np.moveaxis(np.asarray(flux, float)[..., d], d, 0)
            if self.per[d]:
                faces = 0.5 * (f + np.roll(f, 1, axis=0))  # the lower face of each cell
                div = np.roll(faces, -1, axis=0) - faces
            else:
                wall = np.zeros((1,) + f.shape[1:])
                div = np.diff(np.concatenate([wall, 0.5 * (f[1:] + f[:-1]), wall]), axis=0)
            out += np.moveaxis(div, 0, d) / self.h
        return out

    def _grid_info(self) -> kernels.GridInfo:
        inlet_alpha, outlet_p = np.ones((3, 2)), np.zeros((3, 2))
        for d in range(3):
            for s in (0, 1):
                bc = self.bc.face(d, s)
                if isinstance(bc, Inlet):
                    inlet_alpha[d, s] = bc.alpha
                elif isinstance(bc, Outlet):
                    outlet_p[d, s] = bc.p
        return kernels.GridInfo(
            self.h,
            self.dt,
            self.nu,
            np.array(self.per, dtype=np.bool_),
            self.bc.kinds(),
            self.bc.velocities(),
            inlet_alpha,
            outlet_p,
        )

    # ---------------------------------------------------------------- geometry / fields
    @property
    def shape(self) -> tuple[int, int, int]:
        return self.N

    @property
    def u(self) -> np.ndarray:
        """Cell-centred interstitial velocity (nx, ny, nz, 3): mean of the two faces."""
        return np.stack([grid.to_cells(self.uf[c], c, self.per[c]) for c in range(3)], axis=-1)

    def set_velocity(self, u_cell: np.ndarray) -> None:
        """Initialise the face velocities by interpolating a cell-centred (nx, ny, nz, 3) field."""
        for c in range(3):
            self.uf[c][...] = grid.to_faces(np.asarray(u_cell, float)[..., c], c, self.per[c])
        self._apply_boundary_values(self.uf)

    def set_boundaries(self, boundaries: Boundaries) -> None:
        """Change boundary values (e.g. ramp an inlet); the BC kinds and periodicity must stay."""
        for d in range(3):
            for s in (0, 1):
                if type(boundaries.face(d, s)) is not type(self.bc.face(d, s)):
                    raise ValueError("set_boundaries may change values only, not BC kinds")
        self.bc = boundaries
        self._grid = self._grid_info()
        self._apply_boundary_values(self.uf)

    def face_alpha(self, alpha: np.ndarray, c: int, out: np.ndarray | None = None) -> np.ndarray:
        """Voidfraction on the c-faces (linear; zero-gradient ends; inlet faces get Inlet.alpha)."""
        out = np.empty(self.F[c]) if out is None else out
        kernels.cells_to_faces(np.asarray(alpha, float), c, self.per[c], out)
        if not self.per[c]:
            for s in (0, 1):
                bc = self.bc.face(c, s)
                if isinstance(bc, Inlet):
                    out[grid.end_slab(3, self.F[c][c], c, s)] = bc.alpha
        return out

    def _apply_boundary_values(self, uf: list[np.ndarray]) -> None:
        """Normal velocity on wall/inlet faces (outlet faces keep their current value)."""
        for c in range(3):
            if self.per[c]:
                continue
            for s in (0, 1):
                bc = self.bc.face(c, s)
                if isinstance(bc, (Wall, Inlet)):
                    uf[c][grid.end_slab(3, self.F[c][c], c, s)] = bc.velocity[c]

    # ---------------------------------------------------------------- the step
    def step(
        self,
        alpha: np.ndarray | None = None,
        alpha_old: np.ndarray | None = None,
        ksl: np.ndarray | None = None,
        us: np.ndarray | None = None,
        f_expl: np.ndarray | None = None,
        ddt_eps: np.ndarray | None = None,
    ) -> StepReport:
        """Advance by dt. alpha, alpha_old, ksl, ddt_eps: (nx, ny, nz); us, f_expl: (nx, ny, nz, 3).

        Defaults: alpha = 1, alpha_old = alpha (no d eps/dt), ksl = 0, us = 0, f_expl = 0.
        ``ddt_eps`` [1/s], if given, is the d(eps)/dt of the continuity equation whatever ``ddt_alpha``
        (CFDEM's ``useDDTvoidfraction a``: the divergence of the grains' volume flux,
        `flux_divergence`). Returns a `StepReport` (also kept as ``last_report``).
        """
        t0 = time.perf_counter()
        N, dt = self.N, self.dt
        # C-ordered float64 inputs: the compiled kernels see one array type (no recompilation)
        alpha = np.ones(N) if alpha is None else np.ascontiguousarray(alpha, float).reshape(N)
        alpha_old = alpha if alpha_old is None else np.ascontiguousarray(alpha_old, float).reshape(N)
        ksl = np.zeros(N) if ksl is None else np.ascontiguousarray(ksl, float).reshape(N)
        us = np.zeros(N + (3,)) if us is None else np.ascontiguousarray(us, float).reshape(N + (3,))
        self.alpha, self.ksl, self.us = alpha, ksl, us
        if ddt_eps is not None:
            ddt_eps = np.ascontiguousarray(ddt_eps, float).reshape(N)
        elif self.ddt_alpha:
            ddt_eps = np.subtract(alpha, alpha_old, out=self._scratch)
            ddt_eps /= dt
        else:
            ddt_eps = self._zero
        report = StepReport(0.0, 0.0)
        self._momentum_predictor(alpha, alpha_old, ksl=ksl, us=us, f_expl=f_expl, report=report)
        t1 = time.perf_counter()
        report.momentum_time = t1 - t0
        self._correctors(ddt_eps, report)
        self.t += dt
        for c in range(3):
            self.uf[c][...] = self._u[c]
        self._apply_boundary_values(self.uf)

        # diagnostics: the continuity residual of the final flux
        q = tuple(np.multiply(self._eps[c], self.uf[c], out=self._q[c]) for c in range(3))
        cont = self._cont
        kernels.continuity_residual(q, ddt_eps, self.h, self._grid.periodic, cont)
        report.continuity_error = float(np.abs(cont).mean())
        report.ddt_eps_mean = float(np.abs(ddt_eps).mean())
        report.continuity_net = float(cont.mean())
        cont -= ddt_eps
        cont += (alpha - alpha_old) / dt
        report.continuity_error_full = float(np.abs(cont).mean())
        report.max_cfl = max(float(np.abs(self.uf[c]).max()) for c in range(3)) * dt / self.h
        report.wall_time = time.perf_counter() - t0
        report.corrector_time = report.wall_time - report.momentum_time - report.pressure_time
        self.last_report = report
        return report

    def _momentum_predictor(
        self,
        alpha: np.ndarray,
        alpha_old: np.ndarray,
        ksl: np.ndarray,
        us: np.ndarray,
        f_expl: np.ndarray | None,
        report: StepReport,
    ) -> None:
        """UEqn (cfdemSolverPiso.C) per component, solved with the old pressure: A u* = b - e grad p^n
        (e = eps for model A, 1 for model B); the viscous stress div(e' nu grad U), e' = eps under A, 1 under B
        (cfdemCloud.C voidfractionNuEff)."""
        g, per = self._grid, self.per
        viscous_alpha = alpha if self.model_type == "A" else self._ones
        for c in range(3):
            self.face_alpha(alpha, c, self._eps[c])
            if alpha_old is alpha:
                self._eps_old[c][...] = self._eps[c]
            else:
                self.face_alpha(alpha_old, c, self._eps_old[c])
            drag, source = self._drag[c], self._source[c]
            kernels.cells_to_faces(ksl, c, per[c], drag)
            drag /= self.rho  # Ksl/rho on the faces [1/s]
            # (Ksl Us / rho) on the faces, the implicit coupling's explicit part: the mean of the two cells'
            # momentum sources, so that the faces receive what the grains of the cells give (the product of
            # the two means would drop (Ksl_a - Ksl_b)(Us_a - Us_b)/4 at every face where both jump: a quarter of
            # a surface cell's drag at the granular surface)
            np.multiply(ksl, us[..., c], out=self._ksl_us)
            kernels.cells_to_faces(self._ksl_us, c, per[c], source)
            source /= self.rho
            if f_expl is not None:
                f_face = self._residual[c]
                kernels.cells_to_faces(np.ascontiguousarray(f_expl, float)[..., c], c, per[c], f_face)
                f_face /= self.rho
                source += f_face
            np.multiply(self._eps[c], self.uf[c], out=self._flux[c])
            kernels.cells_to_faces(viscous_alpha, c, per[c], self._alpha_face[c])
        scheme = SCHEMES[self.convection]
        divergence = None
        if self.transpose:  # div U^n per cell (times h)
            divergence = self._divergence
            kernels.differences(self.uf[0], 0, per[0], True, divergence)
            for e in (1, 2):
                kernels.differences(self.uf[e], e, per[e], True, self._cell_work[0])
                divergence += self._cell_work[0]
        for c in range(3):
            S, b = self._stencils[c], self._b[c]
            np.divide(self._eps_old[c], self.dt, out=S.diag)
            np.multiply(S.diag, self.uf[c], out=b)  # eps_old u^n / dt
            b += self._source[c]
            np.add(S.diag, self._drag[c], out=S.diag)
            S.lower[...] = 0.0
            S.upper[...] = 0.0
            for d in range(3):
                self._cv_terms(c, d, viscous_alpha, divergence)
                if d == c:  # CV faces = the cells between two c-faces: no box face
                    m = self.F[c][c]
                    first, last, kinds, ghosts = 1, m - 1, (kernels.NO_BOUNDARY,) * 2, (0.0, 0.0)
                else:
                    first, last = 0, self.N[d]
                    kinds = (int(g.kinds[d, 0]), int(g.kinds[d, 1]))
                    ghosts = (float(g.velocity[d, 0, c]), float(g.velocity[d, 1, c]))
                kernels.add_direction(  # type: ignore[call-arg]
                    *self._direction_views[c][d], bool(per[d]), first, last, *kinds, *ghosts, scheme, self.h
                )
            if not per[c]:  # boundary faces of the c-grid: identity rows, they keep u^n
                for s in (0, 1):
                    end = grid.end_slab(3, self.F[c][c], c, s)
                    S.diag[end] = 1.0
                    S.lower[(slice(None), *end)] = 0.0
                    S.upper[(slice(None), *end)] = 0.0
                    b[end] = self.uf[c][end]
        for c in range(3):
            S, b, rhs, u = self._stencils[c], self._b[c], self._rhs[c], self._u[c]
            kernels.subtract_pressure_gradient(c, b, self._pressure_eps[c], self.p, self.h, g.periodic, rhs)
            u[...] = self.uf[c]
            report.momentum_iterations.append(self._solve_momentum(S, rhs, u, self._residual[c]))

    def _cv_terms(
        self, c: int, d: int, alpha: np.ndarray, divergence: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(F, gamma, T) on the CV faces of component c along d (layout of `kernels.add_direction`).

        F: superficial flux eps U^n [m/s] (the mean of the two c-faces for d = c; interpolated along
        c from the d-faces otherwise); gamma = e nu / h^2 with e = `alpha`, the viscous term's
        voidfraction (eps under model A, 1 under B; of the cell for d = c, of the cell edge otherwise);
        T = nu e (dU_d/dx_c - 2/3 delta_cd div U^n) [m/s^2], the stress of ``dev2(T(grad U))`` (0
        without the transpose term).
        """
        F, gamma, T = self._cv[c][d]
        per, h = self.per, self.h
        scale = self.nu / h**2
        if d == c:  # CV face j = cell j - 1
            kernels.cells_to_faces(self._flux[c], c, per[c], F)
            one, two = self._cell_work
            np.multiply(alpha, scale, out=one)
            kernels.cells_to_cv_faces(one, c, per[c], gamma)
            if divergence is None:
                T[...] = 0.0
            else:  # nu e (dU_c/dx_c - 2/3 div U) / h, in the order of the expression
                kernels.differences(self.uf[c], c, per[c], True, two)
                np.multiply(divergence, 2.0 / 3.0, out=one)
                np.subtract(two, one, out=two)
                np.multiply(alpha, self.nu, out=one)
                np.multiply(one, two, out=two)
                two /= h
                kernels.cells_to_cv_faces(two, c, per[c], T)
            return F, gamma, T
        kernels.cells_to_faces(self._flux[d], c, per[c], F)
        edge = self._edge[c][d]
        kernels.cells_to_faces(self._alpha_face[c], d, per[d], edge)
        np.multiply(edge, scale, out=gamma)
        if divergence is None:
            T[...] = 0.0
        else:
            kernels.differences(self.uf[d], c, per[c], False, T)
            T *= edge
            T *= self.nu / h
        return F, gamma, T

    def _solve_momentum(self, S: kernels.Stencil, b: np.ndarray, x: np.ndarray, r: np.ndarray) -> int:
        """S x = b to the `U` controls (OpenFOAM's normalised residual); returns the iterations.

        With CFL << 1 and dt << h^2/nu the matrix is strongly diagonally dominant and a few Jacobi
        sweeps converge; where they stall, Jacobi-preconditioned BiCGStab (scipy) takes over.
        """
        if not b.any():  # the solution of A x = 0
            x[...] = 0.0
            return 0
        until = self.controls.u
        sweeps = kernels.jacobi(S, b, x, r, until.tolerance, until.rel_tol, MAX_JACOBI_SWEEPS)
        if sweeps >= 0:
            return int(sweeps)
        # BiCGStab stops on ||r||_2; ||r||_1 <= sqrt(n) ||r||_2, so this bound meets the normalised one
        total, norm_factor = kernels.residual_and_norm_factor(S, b, x, r)
        tol = max(until.tolerance, until.rel_tol * total / norm_factor) * norm_factor / np.sqrt(b.size)
        A = kernels.as_csr(S)
        count = [0]

        def cb(_x: np.ndarray) -> None:
            count[0] += 1

        xc, info = spla.bicgstab(
            A,
            b.ravel(),
            x0=x.ravel(),
            rtol=0.0,
            atol=tol,
            M=sp.diags(1.0 / S.diag.ravel()),
            maxiter=500,
            callback=cb,
        )
        if info != 0:
            xc = spla.spsolve(A.tocsc(), b.ravel())
        x[...] = xc.reshape(x.shape)
        return count[0]

    def _correctors(self, ddt_eps: np.ndarray, report: StepReport) -> None:
        """The PISO loop of cfdemSolverPiso.C, n_correctors times.

        ``rA = 1/A``, ``HbyA = rA H(U)``; ``laplacian(eps_f e_f rA_f, p) = div(eps_f HbyA_f) + d(eps)/dt``;
        ``U = HbyA - rA e grad p``, e = eps (model A) or 1 (model B). The face flux eps_f U then satisfies
        continuity to the CG tolerance.
        """
        g = self._grid
        for c in range(3):
            kernels.face_conductance(
                c, self._eps[c], self._pressure_eps[c], self._stencils[c].diag, g, self._rA[c], self._w[c]
            )
        w = tuple(self._w)
        t = time.perf_counter()
        kernels.pressure_stencil(w, g.periodic, self.singular, self._pressure.stencil)
        self._pressure.set_operator()
        report.pressure_time += time.perf_counter() - t
        older, last = self._p_first
        p = self.p.copy()
        for j in range(self.controls.n_correctors):
            for c in range(3):
                kernels.off_diagonal_solve(self._stencils[c], self._b[c], self._u[c], self._hbya[c])
                if not self.singular:  # an outlet somewhere (a compiled call costs ~10 us even with none)
                    kernels.outlet_zero_gradient(c, self._hbya[c], g)
                np.multiply(self._eps[c], self._hbya[c], out=self._q[c])
            kernels.pressure_rhs(tuple(self._q), ddt_eps, w, g, self._rhs_p)
            if self.singular:  # a closed box: remove the part no velocity field can satisfy
                report.incompatibility = float(self._rhs_p.mean())
                self._rhs_p -= report.incompatibility
            if j == 0 and older is not None and last is not None:  # extrapolate the last two steps
                np.subtract(2.0 * last, older, out=p)
            t = time.perf_counter()
            report.pressure_iterations.append(self._pressure.solve(self._rhs_p, p, self.controls.pressure(j)))
            report.pressure_time += time.perf_counter() - t
            if j == 0:
                self._p_first = (last, p.copy())
            for c in range(3):
                kernels.correct_velocity(c, self._hbya[c], self._rA[c], self._pressure_eps[c], p, g, self._u[c])
        self.p = p

    # ---------------------------------------------------------------- coupling fields
    def grad_p(self, walls: str = "zeroGradient") -> np.ndarray:
        """Gauss-linear cell gradient of the kinematic pressure, (nx, ny, nz, 3) [m/s^2].

        gradPForce (CFDEMcoupling gradPForce.C): F = -V_p rho grad_p (model A).
        ``walls="zeroGradient"`` is OpenFOAM's fvc::grad with cfdemSolverPiso's zeroGradient p on
        walls/inlets (the boundary face takes the cell value, which halves the gradient in the
        wall-adjacent cells); ``"extrapolate"`` gives wall-adjacent cells the gradient of their
        interior face instead (what the fluid momentum there actually sees).
        """
        if walls not in ("zeroGradient", "extrapolate"):
            raise ValueError(f"walls={walls!r}: not 'zeroGradient' or 'extrapolate'")
        out = np.zeros(self.N + (3,))
        for d in range(3):
            pf = grid.to_faces(self.p, d, self.per[d])
            if not self.per[d]:
                for s in (0, 1):
                    bc = self.bc.face(d, s)
                    if isinstance(bc, Outlet):
                        pf[grid.end_slab(3, pf.shape[d], d, s)] = bc.p
            g = grid.difference_to_cells(pf, d, self.per[d]) / self.h
            if walls == "extrapolate" and not self.per[d]:
                gf = grid.difference_to_faces(self.p, d, False) / self.h  # interior face gradients
                for s in (0, 1):
                    if not isinstance(self.bc.face(d, s), Outlet):
                        g[grid.end_slab(3, g.shape[d], d, s)] = gf[grid.end_slab(3, gf.shape[d], d, s, inset=1)]
            out[..., d] = g
        return out

    def div_tau(self) -> np.ndarray:
        """div(tau) at cell centres, tau = rho nu [grad U + dev(T(grad U))], (nx, ny, nz, 3) [N/m^3].

        viscForce (CFDEMcoupling viscForce.C): F = V_p div_tau. Computed as rho nu [lap U + (2/3)
        grad(div U)] with the MAC divergence and wall/inlet values as Dirichlet data.
        """
        N, per, h = self.N, self.per, self.h
        U = self.u
        lap = np.zeros(N + (3,))
        for c in range(3):
            for d in range(3):
                y = np.moveaxis(U[..., c], d, 0)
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
        divu = np.zeros(N)
        for d in range(3):
            divu += grid.difference_to_cells(self.uf[d], d, per[d]) / h
        gdiv = np.zeros(N + (3,))
        for d in range(3):
            gdiv[..., d] = grid.difference_to_cells(grid.to_faces(divu, d, per[d]), d, per[d]) / h
        return self.rho * self.nu * (lap + (2.0 / 3.0) * gdiv)
