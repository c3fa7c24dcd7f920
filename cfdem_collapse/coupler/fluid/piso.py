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

from . import cell_fields, grid, kernels, stages
from .boundaries import Boundaries, Inlet, Outlet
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
    momentum_time: float = 0.0  #: [s] assembling and solving the momentum predictor (`stages.momentum_predictor`)
    #: [s] the pressure operator: face conductances, stencil, multigrid levels (`stages.pressure_operator`)
    pressure_time: float = 0.0
    #: [s] the correctors: HbyA, right-hand sides, the CG solves, U update, diagnostics (`stages.correctors`)
    corrector_time: float = 0.0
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
        self._scratch = np.zeros(N)
        self._divergence = np.zeros(N)  # div U^n times h, of the transpose term
        self._cell_work = (np.zeros(N), np.zeros(N))  # cell fields of `_cv_terms`
        self._ksl_us = np.zeros(N)  # Ksl Us_c of the component being assembled
        self._rhs_p, self._cont, self._zero = np.zeros(N), np.zeros(N), np.zeros(N)
        self._ones = np.ones(N)  # the viscous term's voidfraction under model B
        self._pressure = PressureSolver(N, self._grid.periodic)
        #: the first corrector's pressure of the step before last and of the last step (initial guesses), of
        #: which the first `_n_first` steps have set `_n_first`
        self._p_first = (np.zeros(N), np.zeros(N))
        self._n_first = 0
        self._no_force = np.zeros(N + (3,))  # f_expl when there is none
        # the stages' view of the work arrays (the same arrays, grouped)
        self._faces = stages.Faces(
            *(
                tuple(x)
                for x in (
                    self.uf, self._eps, self._eps_old, self._drag, self._source, self._flux, self._b, self._rhs,
                    self._u, self._hbya, self._rA, self._w, self._q, self._residual, self._alpha_face,
                    self._pressure_eps,
                )
            )
        )  # fmt: skip
        one, two = self._cell_work
        self._cells = stages.Cells(
            divergence=self._divergence, one=one, two=two, ksl_us=self._ksl_us, rhs_p=self._rhs_p, cont=self._cont,
            ones=self._ones,
        )  # fmt: skip
        flux, gamma, stress = (tuple(tuple(self._cv[c][d][k] for d in range(3)) for c in range(3)) for k in range(3))
        self._momentum = stages.Momentum(flux, gamma, stress, tuple(tuple(self._edge[c]) for c in range(3)))
        self._stencil_tuple = tuple(self._stencils)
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
        """Cell-centred interstitial velocity (nx, ny, nz, 3): mean of the two faces (`cell_fields.cell_velocity`)."""
        out = np.empty(self.N + (3,))
        cell_fields.cell_velocity(tuple(self.uf), self._grid.periodic, out)
        return out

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
        stages.face_alpha(np.ascontiguousarray(alpha, float), c, self._grid, out)
        return out

    def _apply_boundary_values(self, uf: list[np.ndarray]) -> None:
        """Normal velocity on wall/inlet faces (outlet faces keep their current value)."""
        stages.apply_boundary_values(tuple(uf), self._grid)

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
        `flux_divergence`). Three compiled calls (`stages`): the momentum predictor, the pressure operator,
        the correctors. Returns a `StepReport` (also kept as ``last_report``).
        """
        t0 = time.perf_counter()
        alpha, alpha_old, ksl, us, ddt_eps = self._step_inputs(alpha, alpha_old, ksl=ksl, us=us, ddt_eps=ddt_eps)
        return self._advance(t0, alpha, alpha_old, ksl=ksl, us=us, f_expl=f_expl, ddt_eps=ddt_eps)

    def _step_inputs(
        self,
        alpha: np.ndarray | None,
        alpha_old: np.ndarray | None,
        ksl: np.ndarray | None,
        us: np.ndarray | None,
        ddt_eps: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """`step`'s inputs as C-ordered float64 arrays (the compiled stages see one array type: no recompilation),
        their defaults filled in, and the d(eps)/dt of the continuity equation; alpha, ksl, us kept as the last
        step's."""
        N, dt = self.N, self.dt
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
        return alpha, alpha_old, ksl, us, ddt_eps

    def _advance(
        self,
        t0: float,
        alpha: np.ndarray,
        alpha_old: np.ndarray,
        ksl: np.ndarray,
        us: np.ndarray,
        f_expl: np.ndarray | None,
        ddt_eps: np.ndarray,
    ) -> StepReport:
        """The step from `_step_inputs`' arrays (alpha_old is alpha: no d eps/dt), started at perf_counter t0."""
        N, dt = self.N, self.dt
        same_old = alpha_old is alpha
        force = self._no_force if f_expl is None else np.ascontiguousarray(f_expl, float).reshape(N + (3,))
        options = self._options()
        g, faces, stencils = self._grid, self._faces, self._stencil_tuple
        report = StepReport(0.0, 0.0)
        sweeps = stages.momentum_predictor(
            g, faces, self._cells, self._momentum, stencils, self.p, alpha, alpha_old, same_old, ksl, us, force,
            f_expl is not None, options,
        )  # fmt: skip
        for c in np.flatnonzero(sweeps < 0):  # Jacobi stalled: a Krylov solve from where it stopped
            sweeps[c] = self._krylov_momentum(self._stencils[c], self._rhs[c], self._u[c], self._residual[c])
        report.momentum_iterations = [int(s) for s in sweeps]
        t1 = time.perf_counter()
        report.momentum_time = t1 - t0
        stages.pressure_operator(g, faces, stencils, self._pressure.stencil, self._pressure.hierarchy, options)
        t2 = time.perf_counter()
        report.pressure_time = t2 - t1
        p = self.p.copy()  # a new array: a view of the last step's p keeps its values
        until = [self.controls.pressure(j) for j in range(self.controls.n_correctors)]
        controls = np.array([[c.tolerance, c.rel_tol] for c in until])
        iterations, self._n_first, diagnostics = stages.correctors(
            g, faces, self._cells, stencils, self._pressure.hierarchy, self._pressure.work, p, self._p_first,
            self._n_first, alpha, alpha_old, ddt_eps, controls, options,
        )  # fmt: skip
        failed = np.flatnonzero(iterations < 0)
        if failed.size:
            j = int(failed[0])
            raise RuntimeError(f"pressure CG did not reach {self.controls.pressure(j)} in 1000 iterations")
        self.p = p
        self.t += dt
        report.pressure_iterations = [int(i) for i in iterations]
        (
            report.incompatibility,
            report.continuity_error,
            report.continuity_net,
            report.continuity_error_full,
            report.ddt_eps_mean,
            report.max_cfl,
        ) = (float(x) for x in diagnostics)
        report.wall_time = time.perf_counter() - t0
        report.corrector_time = report.wall_time - (t2 - t0)
        self.last_report = report
        return report

    def _options(self) -> stages.StepOptions:
        until = self.controls.u
        return stages.StepOptions(
            rho=self.rho,
            scheme=SCHEMES[self.convection],
            transpose=self.transpose,
            model_a=self.model_type is ModelType.A,
            singular=self.singular,
            u_tolerance=until.tolerance,
            u_rel_tol=until.rel_tol,
            max_sweeps=MAX_JACOBI_SWEEPS,
        )

    def _krylov_momentum(self, S: kernels.Stencil, b: np.ndarray, x: np.ndarray, r: np.ndarray) -> int:
        """S x = b to the `U` controls (OpenFOAM's normalised residual) by Jacobi-preconditioned BiCGStab (scipy)
        from x, where the Jacobi sweeps stalled; returns its iterations.

        With CFL << 1 and dt << h^2/nu the matrix is strongly diagonally dominant and a few Jacobi
        sweeps converge (`stages.momentum_predictor`); this is the fall-back.
        """
        until = self.controls.u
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

    # ---------------------------------------------------------------- coupling fields
    def grad_p(self) -> np.ndarray:
        """Gauss-linear cell gradient of the kinematic pressure, (nx, ny, nz, 3) [m/s^2] (`cell_fields`).

        gradPForce (CFDEMcoupling gradPForce.C): F = -V_p rho grad_p (model A), OpenFOAM's fvc::grad with
        cfdemSolverPiso's zeroGradient p on walls/inlets (the boundary face takes the cell value, which halves the
        gradient in the wall-adjacent cells) and the fixed p of an outlet.
        """
        out = np.empty(self.N + (3,))
        cell_fields.pressure_gradient(self.p, self._grid, out)
        return out

    def div_tau(self) -> np.ndarray:
        """div(tau) at cell centres, tau = rho nu [grad U + dev(T(grad U))], (nx, ny, nz, 3) [N/m^3].

        viscForce (CFDEMcoupling viscForce.C): F = V_p div_tau. Computed as rho nu [lap U + (2/3)
        grad(div U)] with the MAC divergence and wall/inlet values as Dirichlet data (`cell_fields.div_tau`).
        """
        out = np.empty(self.N + (3,))
        cell_fields.div_tau(tuple(self.uf), self._grid, self.rho, self.nu, out)
        return out
