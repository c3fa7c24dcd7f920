"""Fluid half of the built-in CFD-DEM coupler: volume-averaged incompressible flow, CFDEM model A or B.

What is solved
--------------
The equations of CFDEMcoupling's ``cfdemSolverPiso`` with ``modelType A`` (cfdemSolverPiso.C;
J19 = Jing et al. 2019, Appendix C.1, eq. C.1) or ``B``. Per unit fluid density, with kinematic pressure p
(p/rho, m^2/s^2), interstitial velocity U, voidfraction eps, and **no gravity in the fluid**
(hydrostatic buoyancy is the particles' Archimedes force, CFDEMcoupling's Archimedes.C)::

    d(eps U)/dt - U d(eps)/dt + div(phi U) - U div(phi)
        - div(eps nu grad U) - div(eps nu dev2(T(grad U)))
        = -eps grad p - (Ksl/rho) (U - Us) + f_expl/rho                              (M)
    d(eps)/dt + div(eps U) = 0                                                        (C)

where phi = eps_f U_f is the superficial face flux. Model B (Zhou et al. 2010's set II) has -grad p
in place of -eps grad p in (M); its pressure equation and corrector follow (below, eps_f^2 -> eps_f
and eps grad p -> grad p). ``f_expl`` [N/m^3] is an extra explicit force density given by the caller;
``Ksl`` [kg m^-3 s^-1] is the implicit momentum-exchange coefficient of CFDEMcoupling's
implicitCouple model, in the diagonal of the momentum matrix, so
``Ksl dt / (rho eps) >> 1`` is stable. Continuity (C) includes d(eps)/dt (CFDEM's
``useDDTvoidfraction``; pass ``ddt_alpha=False`` for cfdemSolverPiso's default, which drops it).

Discretisation
--------------
Uniform Cartesian box of cubic cells (edge h), staggered (MAC) grid (`grid`): p, eps, Ksl, Us at
cell centres, component c of U on the faces normal to c, so the face flux needs no Rhie-Chow
interpolation. One time step (`piso.PisoSolver.step`), as cfdemSolverPiso's PISO loop:

1. momentum predictor (`stages.momentum_predictor`, UEqn.H): Euler, convection with the old flux
   (``linear``, ``upwind`` or ``limitedLinear``), ``-div(eps nu grad U)``, implicit Ksl/rho, the
   explicit transpose part; solved with the old pressure by Jacobi sweeps (BiCGStab fall-back);
2. n_correctors times (pEqn.H): ``rA = 1/A``, ``HbyA``, the pressure equation
   ``div(eps_f^2 rA_f grad p) = div(eps_f HbyA) + d(eps)/dt`` (`pressure`: CG with a geometric
   multigrid V-cycle, warm-started from the extrapolated pressure), ``U = HbyA - rA eps grad p``.

Every operator is a matrix-free 7-point stencil compiled with numba, on work arrays allocated once; the
step is three compiled calls (`stages`: the predictor, the pressure operator, the correctors), with no
Python between its kernels.
Without any Outlet the pressure is fixed by doubling the diagonal of cell 0 (OpenFOAM's
setReference) and the mean of the right-hand side (a net d(eps)/dt no velocity field can satisfy)
is removed and reported as `StepReport.incompatibility`.

Modules: `boundaries` (the conditions of each box face), `grid` (MAC-grid interpolation and
differences for the coupling fields), `kernels` (the compiled stencils), `pressure` (the pressure
solve), `stages` (the step's compiled stages), `cell_fields` (u, grad p, div tau at the cells for the exchange), `piso`
(`PisoSolver`, `StepReport`), `solver` (`FluidSolver`: the box's axes reversed for the kernels),
`openfoam` (blockMeshDict and volFields via foamlib).
"""

from .boundaries import BC, PATCH_NAMES, Boundaries, Inlet, Outlet, Periodic, Wall
from .openfoam import blockmesh_dict
from .piso import StepReport
from .solver import FluidSolver

__all__ = [
    "BC",
    "PATCH_NAMES",
    "Boundaries",
    "FluidSolver",
    "Inlet",
    "Outlet",
    "Periodic",
    "StepReport",
    "Wall",
    "blockmesh_dict",
]
