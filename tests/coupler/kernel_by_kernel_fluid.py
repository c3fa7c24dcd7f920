"""The PISO step kernel by kernel, with NumPy between the kernels: the test oracle of `stages`' compiled stages.

`KernelByKernelSolver` is `piso.PisoSolver` whose `step` runs as it did before the stages were compiled into three
calls: each kernel of `kernels` and `pressure` called from Python, the fields between them computed by NumPy; and
its coupling fields `u`, `grad_p` and `div_tau` are the NumPy expressions that `cell_fields` compiles. It
does the same floating-point operations in the same order (the closed box's mean of the pressure right-hand side
is `stages.mean`'s C-order sum here too), so its state must equal the solver's to the last bit, step after step
(tests/coupler/test_fluid_stages.py).
"""

from __future__ import annotations

import time

import numpy as np

from cfdem_collapse.coupler.fluid import grid, kernels, stages
from cfdem_collapse.coupler.fluid.boundaries import Inlet, Outlet, Wall
from cfdem_collapse.coupler.fluid.piso import MAX_JACOBI_SWEEPS, SCHEMES, PisoSolver, StepReport


class KernelByKernelSolver(PisoSolver):
    """`PisoSolver` stepped one kernel at a time (the module docstring)."""

    def __init__(self, *args, **options) -> None:
        super().__init__(*args, **options)
        #: the first corrector's pressure of the step before last and of the last step (initial guesses)
        self._p_first: tuple[np.ndarray | None, np.ndarray | None] = (None, None)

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
        """The step kernel by kernel (the module docstring)."""
        dt = self.dt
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
                kernels.add_direction(
                    *self._cv[c][d],
                    self.uf[c],
                    S.diag,
                    S.lower[d],
                    S.upper[d],
                    b,
                    d,
                    bool(per[d]),
                    first,
                    last,
                    *kinds,
                    *ghosts,
                    scheme,
                    self.h,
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
        """S x = b: Jacobi sweeps to the `U` controls, BiCGStab where they stall (`PisoSolver._krylov_momentum`)."""
        if not b.any():  # the solution of A x = 0
            x[...] = 0.0
            return 0
        until = self.controls.u
        sweeps = kernels.jacobi(S, b, x, r, until.tolerance, until.rel_tol, MAX_JACOBI_SWEEPS)
        return int(sweeps) if sweeps >= 0 else self._krylov_momentum(S, b, x, r)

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
                report.incompatibility = float(stages.mean(self._rhs_p))  # as `stages`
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

    @property
    def u(self) -> np.ndarray:
        """Cell-centred interstitial velocity (nx, ny, nz, 3): mean of the two faces, in NumPy."""
        return np.stack([grid.to_cells(self.uf[c], c, self.per[c]) for c in range(3)], axis=-1)

    def grad_p(self) -> np.ndarray:
        """Gauss-linear cell gradient of p (zeroGradient on walls and inlets, an outlet's fixed p), in NumPy."""
        out = np.zeros(self.N + (3,))
        for d in range(3):
            pf = grid.to_faces(self.p, d, self.per[d])
            if not self.per[d]:
                for s in (0, 1):
                    bc = self.bc.face(d, s)
                    if isinstance(bc, Outlet):
                        pf[grid.end_slab(3, pf.shape[d], d, s)] = bc.p
            out[..., d] = grid.difference_to_cells(pf, d, self.per[d]) / self.h
        return out

    def div_tau(self) -> np.ndarray:
        """div(tau) at cell centres, tau = rho nu [grad U + dev(T(grad U))], (nx, ny, nz, 3) [N/m^3].

        viscForce (CFDEMcoupling viscForce.C): F = V_p div_tau. Computed as rho nu [lap U + (2/3)
        grad(div U)] in NumPy, with the MAC divergence and wall/inlet values as Dirichlet data.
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
