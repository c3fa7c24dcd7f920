"""The PISO step's stages, each one compiled call: the momentum predictor, the pressure operator, the correctors.

`piso.PisoSolver.step` calls them in turn. Each runs the kernels of `kernels` and `pressure` in the order
cfdemSolverPiso.C runs UEqn.H and pEqn.H, on the solver's work arrays (allocated once), with no Python
between two kernels: a step costs three dispatches instead of a hundred, each of which unboxed its
arrays and, around it, NumPy temporaries. Every floating-point operation is the one the kernels and the
NumPy expressions between them did before, in the same order (`tests/coupler/kernel_by_kernel_fluid.py`
keeps that kernel-by-kernel step as the oracle, and the tests compare the two to the last bit).

The three stages release the GIL (``nogil``): on the coupler's fluid thread (`coupler.engine`) a step runs
beside the main thread's Python as well as beside LIGGGHTS.

Arguments are grouped in named tuples of the solver's arrays: `Faces` holds per-component face fields
(each a tuple of the three components' arrays), `Cells` the cell work fields; `Momentum` the momentum
control-volume faces of every (component, direction).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from . import kernels
from .kernels import INLET, NO_BOUNDARY, WALL
from .pressure import pcg, rebuild

__all__ = ["Cells", "Faces", "Momentum", "StepOptions", "correctors", "mean", "momentum_predictor", "pressure_operator"]


class Faces(NamedTuple):
    """A step's fields on the faces of each component c (each entry: a tuple of three arrays, one per c)."""

    uf: tuple  #: the face velocity u^n (the solver's state)
    eps: tuple  #: voidfraction eps_f
    eps_old: tuple  #: the old voidfraction on the faces
    drag: tuple  #: Ksl / rho [1/s]
    source: tuple  #: (Ksl Us + f_expl) / rho [m/s^2]
    flux: tuple  #: eps_f u^n [m/s]
    b: tuple  #: the momentum right-hand side without the pressure gradient
    rhs: tuple  #: the predictor's right-hand side (b - e grad p^n)
    u: tuple  #: u* and the corrected velocities
    hbya: tuple  #: HbyA
    rA: tuple  #: 1 / A
    w: tuple  #: the pressure equation's face conductances
    q: tuple  #: eps_f HbyA, then eps_f u
    residual: tuple  #: the momentum solve's residual (and f_expl on the faces)
    alpha_face: tuple  #: the viscous term's voidfraction on the c-faces
    pressure_eps: tuple  #: the voidfraction the pressure gradient carries: eps (model A), 1 (model B)


class Cells(NamedTuple):
    """A step's cell work fields."""

    divergence: np.ndarray  #: div U^n times h (the transpose term)
    one: np.ndarray  #: scratch
    two: np.ndarray  #: scratch
    ksl_us: np.ndarray  #: Ksl Us_c of the component being assembled
    rhs_p: np.ndarray  #: the pressure equation's right-hand side
    cont: np.ndarray  #: the continuity residual
    ones: np.ndarray  #: 1 (the viscous term's voidfraction under model B)


class Momentum(NamedTuple):
    """The momentum control-volume faces of component c along direction d, [c][d] (`kernels.add_direction`)."""

    F: tuple  #: superficial flux eps U^n [m/s]
    gamma: tuple  #: e nu / h^2 [1/s]
    T: tuple  #: the explicit stress flux [m/s^2]
    edge: tuple  #: alpha on the cell edges (c-face, d-face), d != c


class StepOptions(NamedTuple):
    """The solver's constant settings, as the stages read them."""

    rho: float  #: [kg/m^3]
    scheme: int  #: `kernels.LINEAR`, `UPWIND` or `LIMITED_LINEAR`
    transpose: bool  #: the explicit div(e nu dev2(T(grad U))) term
    model_a: bool  #: modelType A (else B)
    singular: bool  #: no outlet: p needs a reference, the right-hand side's mean is removed
    u_tolerance: float  #: the U solver's tolerance
    u_rel_tol: float  #: and relTol
    max_sweeps: int  #: Jacobi sweeps before the BiCGStab fall-back


@numba.njit(cache=True, inline="always")
def _plane(x, ax, i):
    """The 2-d slab i of x along ax (a view)."""
    if ax == 0:
        return x[i, :, :]
    if ax == 1:
        return x[:, i, :]
    return x[:, :, i]


@numba.njit(cache=True)
def mean(x):
    """The mean of x, summed in C order (the same bits in every caller)."""
    total = 0.0
    for v in x.ravel():
        total += v
    return total / x.size


@numba.njit(cache=True)
def _mean_abs(x):
    total = 0.0
    for v in x.ravel():
        total += abs(v)
    return total / x.size


@numba.njit(cache=True)
def face_alpha(alpha, c, grid, out):
    """Voidfraction on the c-faces (`kernels.cells_to_faces`); an inlet's faces get its Inlet.alpha."""
    kernels.cells_to_faces(alpha, c, grid.periodic[c], out)
    if not grid.periodic[c]:
        for s in range(2):
            if grid.kinds[c, s] == INLET:
                _plane(out, c, 0 if s == 0 else out.shape[c] - 1)[:, :] = grid.inlet_alpha[c, s]


@numba.njit(cache=True)
def apply_boundary_values(uf, grid):
    """The normal velocity of wall and inlet faces on uf (outlet faces keep their value)."""
    for c in range(3):
        if grid.periodic[c]:
            continue
        for s in range(2):
            if grid.kinds[c, s] == WALL or grid.kinds[c, s] == INLET:
                _plane(uf[c], c, 0 if s == 0 else uf[c].shape[c] - 1)[:, :] = grid.velocity[c, s, c]


@numba.njit(cache=True)
def _face_inputs(grid, faces, cells, alpha, alpha_old, same_old, ksl, us, f_expl, has_f_expl, viscous_alpha, options):
    """eps, eps_old, Ksl/rho, the explicit source, the old flux and `viscous_alpha` (the viscous term's voidfraction)
    on each component's faces."""
    per = grid.periodic
    for c in range(3):
        face_alpha(alpha, c, grid, faces.eps[c])
        if same_old:
            faces.eps_old[c][...] = faces.eps[c]
        else:
            face_alpha(alpha_old, c, grid, faces.eps_old[c])
        drag, source = faces.drag[c], faces.source[c]
        kernels.cells_to_faces(ksl, c, per[c], drag)
        drag /= options.rho
        # the mean of the two cells' Ksl Us, so that the faces receive what the grains of the cells give (the product
        # of the two means would drop (Ksl_a - Ksl_b)(Us_a - Us_b)/4 at every face where both jump)
        np.multiply(ksl, us[:, :, :, c], cells.ksl_us)
        kernels.cells_to_faces(cells.ksl_us, c, per[c], source)
        source /= options.rho
        if has_f_expl:
            f_face = faces.residual[c]
            kernels.cells_to_faces(f_expl[:, :, :, c], c, per[c], f_face)
            f_face /= options.rho
            source += f_face
        np.multiply(faces.eps[c], faces.uf[c], faces.flux[c])
        kernels.cells_to_faces(viscous_alpha, c, per[c], faces.alpha_face[c])


@numba.njit(cache=True)
def _cv_terms(c, d, grid, faces, cells, momentum, alpha, options):
    """(F, gamma, T) on the CV faces of component c along d (the layout of `kernels.add_direction`).

    F: superficial flux eps U^n [m/s] (the mean of the two c-faces for d = c; interpolated along c from the
    d-faces otherwise); gamma = e nu / h^2 with e = `alpha`, the viscous term's voidfraction (eps under model A,
    1 under B; of the cell for d = c, of the cell edge otherwise); T = nu e (dU_d/dx_c - 2/3 delta_cd div U^n)
    [m/s^2], the stress of ``dev2(T(grad U))`` (0 without the transpose term).
    """
    F, gamma, T = momentum.F[c][d], momentum.gamma[c][d], momentum.T[c][d]
    per, h, nu = grid.periodic, grid.h, grid.nu
    scale = nu / h**2
    if d == c:  # CV face j = cell j - 1
        kernels.cells_to_faces(faces.flux[c], c, per[c], F)
        one, two = cells.one, cells.two
        np.multiply(alpha, scale, one)
        kernels.cells_to_cv_faces(one, c, per[c], gamma)
        if not options.transpose:
            T[...] = 0.0
        else:  # nu e (dU_c/dx_c - 2/3 div U) / h, in the order of the expression
            kernels.differences(faces.uf[c], c, per[c], True, two)
            np.multiply(cells.divergence, 2.0 / 3.0, one)
            np.subtract(two, one, two)
            np.multiply(alpha, nu, one)
            np.multiply(one, two, two)
            two /= h
            kernels.cells_to_cv_faces(two, c, per[c], T)
        return
    kernels.cells_to_faces(faces.flux[d], c, per[c], F)
    edge = momentum.edge[c][d]
    kernels.cells_to_faces(faces.alpha_face[c], d, per[d], edge)
    np.multiply(edge, scale, gamma)
    if not options.transpose:
        T[...] = 0.0
    else:
        kernels.differences(faces.uf[d], c, per[c], False, T)
        T *= edge
        T *= nu / h


@numba.njit(cache=True, nogil=True)
def momentum_predictor(
    grid, faces, cells, momentum, stencils, p, alpha, alpha_old, same_old, ksl, us, f_expl, has_f_expl, options
):
    """UEqn (cfdemSolverPiso.C) of every component, solved with the old pressure: A u* = b - e grad p^n.

    Assembles each component's 7-point rows (Euler with eps_old, the implicit Ksl/rho, `kernels.add_direction`
    along each direction; identity rows on the box faces of its own axis, which keep u^n), subtracts e grad p^n
    (e = eps_f under model A, 1 under B) and solves by Jacobi sweeps to the U controls (`kernels.jacobi`).
    Returns the sweeps of each component, -1 where Jacobi stalled (the caller then solves that component with a
    Krylov method from where Jacobi stopped), 0 where the right-hand side is 0 (u* = 0).
    """
    per, dt = grid.periodic, grid.dt
    viscous_alpha = alpha if options.model_a else cells.ones
    _face_inputs(grid, faces, cells, alpha, alpha_old, same_old, ksl, us, f_expl, has_f_expl, viscous_alpha, options)
    if options.transpose:  # div U^n per cell (times h)
        divergence = cells.divergence
        kernels.differences(faces.uf[0], 0, per[0], True, divergence)
        for e in (1, 2):
            kernels.differences(faces.uf[e], e, per[e], True, cells.one)
            divergence += cells.one
    for c in range(3):
        S, b, uf = stencils[c], faces.b[c], faces.uf[c]
        np.divide(faces.eps_old[c], dt, S.diag)
        np.multiply(S.diag, uf, b)  # eps_old u^n / dt
        b += faces.source[c]
        np.add(S.diag, faces.drag[c], S.diag)
        S.lower[...] = 0.0
        S.upper[...] = 0.0
        for d in range(3):
            _cv_terms(c, d, grid, faces, cells, momentum, viscous_alpha, options)
            if d == c:  # CV faces = the cells between two c-faces: no box face
                first, last, ghost_lo, ghost_hi = 1, uf.shape[c] - 1, 0.0, 0.0
                kind_lo, kind_hi = NO_BOUNDARY, NO_BOUNDARY
            else:
                first, last = 0, alpha.shape[d]
                kind_lo, kind_hi = grid.kinds[d, 0], grid.kinds[d, 1]
                ghost_lo, ghost_hi = grid.velocity[d, 0, c], grid.velocity[d, 1, c]
            kernels.add_direction(
                momentum.F[c][d], momentum.gamma[c][d], momentum.T[c][d], uf, S.diag, S.lower[d], S.upper[d], b, d,
                per[d], first, last, kind_lo, kind_hi, ghost_lo, ghost_hi, options.scheme, grid.h,
            )  # fmt: skip
        if not per[c]:  # boundary faces of the c-grid: identity rows, they keep u^n
            for s in range(2):
                end = 0 if s == 0 else uf.shape[c] - 1
                _plane(S.diag, c, end)[:, :] = 1.0
                for e in range(3):
                    _plane(S.lower[e], c, end)[:, :] = 0.0
                    _plane(S.upper[e], c, end)[:, :] = 0.0
                _plane(b, c, end)[:, :] = _plane(uf, c, end)
    sweeps = np.zeros(3, np.int64)
    for c in range(3):
        S, rhs, u = stencils[c], faces.rhs[c], faces.u[c]
        kernels.subtract_pressure_gradient(c, faces.b[c], faces.pressure_eps[c], p, grid.h, per, rhs)
        u[...] = faces.uf[c]
        if not rhs.any():  # the solution of A x = 0
            u[...] = 0.0
            continue
        sweeps[c] = kernels.jacobi(
            S, rhs, u, faces.residual[c], options.u_tolerance, options.u_rel_tol, options.max_sweeps
        )
    return sweeps


@numba.njit(cache=True, nogil=True)
def pressure_operator(grid, faces, stencils, pressure_stencil, hierarchy, options):
    """rA and the face conductances of pEqn.H (`kernels.face_conductance`), the pressure stencil and its
    multigrid levels (`pressure.rebuild`)."""
    for c in range(3):
        kernels.face_conductance(
            c, faces.eps[c], faces.pressure_eps[c], stencils[c].diag, grid, faces.rA[c], faces.w[c]
        )
    kernels.pressure_stencil(faces.w, grid.periodic, options.singular, pressure_stencil)
    rebuild(hierarchy)


@numba.njit(cache=True, nogil=True)
def correctors(
    grid, faces, cells, stencils, hierarchy, work, p, p_first, n_first, alpha, alpha_old, ddt_eps, controls, options
):
    """The PISO loop of cfdemSolverPiso.C (pEqn.H), once per row of `controls`, then u^n+1 and the step's
    diagnostics.

    Per corrector j: HbyA = (b - offdiag u) / A (outlets zero gradient), the pressure equation's right-hand side
    -div(eps_f HbyA) - d(eps)/dt (without an outlet its mean removed), p from CG with the V-cycle (`pressure.pcg`)
    to controls[j] = (tolerance, relTol), warm-started in the first corrector from 2 p_last - p_older of
    ``p_first`` (the first correctors' pressures of the last two steps, of which ``n_first`` are set), and
    u = HbyA - rA e grad p. p: the pressure, updated in place; work: `pcg`'s four work arrays.

    Returns (iterations per corrector, n_first after this step, the diagnostics: incompatibility, continuity
    error, its signed mean, the full continuity error, mean |d eps/dt|, max CFL); iterations[j] = -1 where CG did
    not converge (the loop stops there).
    """
    older, last = p_first
    singular = options.singular
    n = len(controls)
    iterations = np.zeros(n, np.int64)
    incompatibility = 0.0
    for j in range(n):
        for c in range(3):
            kernels.off_diagonal_solve(stencils[c], faces.b[c], faces.u[c], faces.hbya[c])
            if not singular:  # an outlet somewhere
                kernels.outlet_zero_gradient(c, faces.hbya[c], grid)
            np.multiply(faces.eps[c], faces.hbya[c], faces.q[c])
        rhs_p = cells.rhs_p
        kernels.pressure_rhs(faces.q, ddt_eps, faces.w, grid, rhs_p)
        if singular:  # a closed box: remove the part no velocity field can satisfy
            incompatibility = mean(rhs_p)
            rhs_p -= incompatibility
        if j == 0 and n_first >= 2:  # extrapolate the last two steps
            np.subtract(2.0 * last, older, p)
        it, info = pcg(hierarchy, rhs_p, p, controls[j, 0], controls[j, 1], 1000, *work)
        if info != 0:
            iterations[j] = -1
            return iterations, n_first, np.zeros(6)
        iterations[j] = it
        if j == 0:
            older[...] = last
            last[...] = p
            n_first = min(n_first + 1, 2)
        for c in range(3):
            kernels.correct_velocity(c, faces.hbya[c], faces.rA[c], faces.pressure_eps[c], p, grid, faces.u[c])
    for c in range(3):
        faces.uf[c][...] = faces.u[c]
    apply_boundary_values(faces.uf, grid)
    for c in range(3):  # the continuity residual of the final flux
        np.multiply(faces.eps[c], faces.uf[c], faces.q[c])
    cont = cells.cont
    kernels.continuity_residual(faces.q, ddt_eps, grid.h, grid.periodic, cont)
    diagnostics = np.zeros(6)
    diagnostics[0] = incompatibility
    diagnostics[1] = _mean_abs(cont)
    diagnostics[2] = mean(cont)
    diagnostics[4] = _mean_abs(ddt_eps)
    cont -= ddt_eps  # the residual with the voidfraction's own change, whatever the continuity form
    cont += (alpha - alpha_old) / grid.dt
    diagnostics[3] = _mean_abs(cont)
    fastest = 0.0
    for c in range(3):
        fastest = max(fastest, np.abs(faces.uf[c]).max())
    diagnostics[5] = fastest * grid.dt / grid.h
    return iterations, n_first, diagnostics
