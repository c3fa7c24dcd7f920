"""`FluidSolver`: the box's fluid in the box's axes, solved on the axes reversed so that x is contiguous.

The compiled kernels run their innermost loop along the last axis of their arrays. In the collapse box
that axis would be z, the periodic width of a few cells, where a loop of 5 iterations costs its overhead
at every point; along x, the box's length, the loop is long and vectorises. So the `piso.PisoSolver`
underneath works on arrays of shape (nz, ny, nx): axis d of the solver is axis 2 - d of the box, and so
are the velocity components and the box faces (left/right <-> front/back). A field in blockMesh order (x
fastest, as the coupler's exchange fills it) is then a C-ordered (nz, ny, nx) array without a copy.

Every public argument and result here is in the box's axes, (nx, ny, nz[, 3]), as before the reversal;
results are views (``p``, ``uf``, ``alpha``) or new arrays (``u``, `grad_p`, `div_tau`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cfdem_collapse.scene.definition import ContinuityForm

from . import openfoam
from .boundaries import BC, Boundaries, Inlet, Wall
from .controls import TIGHT, SolverControls
from .piso import PisoSolver, StepReport

__all__ = ["FluidSolver", "reversed_boundaries"]

if TYPE_CHECKING:
    from cfdem_collapse.coupler.settings import CouplingSettings


def _reversed_bc(bc: BC) -> BC:
    if isinstance(bc, Wall):
        return Wall(bc.velocity[::-1])
    if isinstance(bc, Inlet):
        return Inlet(bc.velocity[::-1], bc.alpha)
    return bc  # Outlet, Periodic: no direction


def reversed_boundaries(bc: Boundaries) -> Boundaries:
    """The same box with its axes reversed (x <-> z): left/right <-> front/back, velocity components reversed."""
    r = _reversed_bc
    return Boundaries(
        left=r(bc.front), right=r(bc.back), bottom=r(bc.bottom), top=r(bc.top), front=r(bc.left), back=r(bc.right)
    )


def _cells_in(x: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """A (nx, ny, nz) cell field as the solver's (nz, ny, nx) (a view)."""
    return np.asarray(x, dtype=float).reshape(shape).T


def _vectors_in(v: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """A (nx, ny, nz, 3) vector field as the solver's (nz, ny, nx, 3), components reversed (a view)."""
    return np.asarray(v, dtype=float).reshape(shape + (3,)).transpose(2, 1, 0, 3)[..., ::-1]


def _vectors_out(v: np.ndarray) -> np.ndarray:
    """The solver's (nz, ny, nx, 3) as the box's (nx, ny, nz, 3) (a view)."""
    return v.transpose(2, 1, 0, 3)[..., ::-1]


def _of_solver(name: str, doc: str) -> Any:
    """A read-only attribute of the `PisoSolver` underneath (settings and scalars need no reordering)."""
    return property(lambda self: getattr(self.solver, name), doc=doc)


def _input_of_solver(name: str, vector: bool) -> Any:
    """A step input of the `PisoSolver` underneath (alpha, ksl, us) in the box's axes, to read or to set."""

    def get(self: FluidSolver) -> np.ndarray:
        value = getattr(self.solver, name)
        return _vectors_out(value) if vector else value.T

    def put(self: FluidSolver, value: np.ndarray) -> None:
        inside = _vectors_in(value, self.N) if vector else _cells_in(value, self.N)
        setattr(self.solver, name, np.ascontiguousarray(inside))

    return property(get, put, doc=f"the last step's {name} (nx, ny, nz{', 3' if vector else ''})")


class FluidSolver:
    """Volume-averaged incompressible fluid (CFDEM model A or B) in a box; see the package docstring.

    Parameters as `piso.PisoSolver`, in the box's axes: shape (nx, ny, nz) cells; h: cell edge [m]; nu:
    kinematic viscosity [m^2/s]; rho: fluid density [kg/m^3]; dt: time step [s]; boundaries: `Boundaries`;
    options: PisoSolver's keywords (convection, transpose, ddt_alpha, controls, model_type).

    State: ``uf[c]`` face velocities (interstitial) of component c, ``p`` kinematic pressure (both views
    of the solver's own arrays: writing to them sets the state), ``t`` time; ``u`` the cell-centred
    (nx, ny, nz, 3) velocity for coupling; ``alpha``, ``ksl``, ``us`` the last step's inputs (what
    `write_openfoam` writes).
    """

    def __init__(
        self,
        shape: tuple[int, int, int],
        h: float,
        nu: float,
        rho: float,
        dt: float,
        boundaries: Boundaries | None = None,
        **options: Any,
    ) -> None:
        self.N: tuple[int, int, int] = tuple(int(n) for n in shape)  # type: ignore[assignment]
        if len(self.N) != 3:
            raise ValueError(f"shape={shape}: must be three positive cell counts")
        self.bc = boundaries or Boundaries()
        self.solver = PisoSolver(self.N[::-1], h, nu, rho, dt=dt, boundaries=reversed_boundaries(self.bc), **options)

    @classmethod
    def from_settings(
        cls,
        shape: tuple[int, int, int],
        h: float,
        settings: CouplingSettings,
        *,
        boundaries: Boundaries | None = None,
        controls: SolverControls | None = None,
    ) -> FluidSolver:
        """The coupled fluid of `settings` (nu, rho_f, the CFD step, the model type; ``ddt_alpha`` for the
        continuity form ``b``) in the scene's box (`Boundaries.scene_box`) unless `boundaries` says otherwise."""
        return cls(
            shape,
            h,
            nu=settings.nu,
            rho=settings.rho_f,
            dt=settings.dt,
            boundaries=boundaries or Boundaries.scene_box(),
            ddt_alpha=settings.continuity is ContinuityForm.B,  # couplingProperties' useDDTvoidfraction
            controls=controls or TIGHT,
            model_type=settings.model_type,
        )

    # ---------------------------------------------------------------- the solver's settings and state
    @property
    def shape(self) -> tuple[int, int, int]:
        return self.N

    h = _of_solver("h", "cell edge [m]")
    nu = _of_solver("nu", "kinematic viscosity [m^2/s]")
    rho = _of_solver("rho", "fluid density [kg/m^3]")
    dt = _of_solver("dt", "time step [s]")
    t = _of_solver("t", "time [s]")
    model_type = _of_solver("model_type", "CFDEM's modelType, A or B")
    controls = _of_solver("controls", "when the solves stop, and the PISO correctors (`controls.SolverControls`)")
    last_report = _of_solver("last_report", "the last step's `StepReport` (None before the first)")

    @property
    def p(self) -> np.ndarray:
        """Kinematic pressure (nx, ny, nz) [m^2/s^2] (a view)."""
        return self.solver.p.T

    @p.setter
    def p(self, value: np.ndarray) -> None:
        self.solver.p = np.ascontiguousarray(_cells_in(value, self.N))

    @property
    def uf(self) -> list[np.ndarray]:
        """Face velocities of the components x, y, z, each on its face grid in the box's axes (views)."""
        return [self.solver.uf[2 - c].T for c in range(3)]

    alpha = _input_of_solver("alpha", vector=False)
    ksl = _input_of_solver("ksl", vector=False)
    us = _input_of_solver("us", vector=True)

    @property
    def u(self) -> np.ndarray:
        """Cell-centred interstitial velocity (nx, ny, nz, 3): mean of the two faces."""
        return _vectors_out(self.solver.u)

    # ---------------------------------------------------------------- setting up
    def cell_centres(self) -> np.ndarray:
        """(n, 3) cell centres in C order of the (nx, ny, nz) arrays (use .reshape(nx, ny, nz, 3))."""
        ax = [(np.arange(n) + 0.5) * self.h for n in self.N]
        X, Y, Z = np.meshgrid(*ax, indexing="ij")
        return np.stack([X, Y, Z], axis=-1).reshape(-1, 3)

    def set_velocity(self, u_cell: np.ndarray) -> None:
        """Initialise the face velocities by interpolating a cell-centred (nx, ny, nz, 3) field."""
        self.solver.set_velocity(_vectors_in(u_cell, self.N))

    def set_boundaries(self, boundaries: Boundaries) -> None:
        """Change boundary values (e.g. ramp an inlet); the BC kinds and periodicity must stay."""
        self.solver.set_boundaries(reversed_boundaries(boundaries))
        self.bc = boundaries

    def face_alpha(self, alpha: np.ndarray, c: int) -> np.ndarray:
        """Voidfraction on the c-faces (linear; zero-gradient ends; inlet faces get Inlet.alpha)."""
        return self.solver.face_alpha(np.ascontiguousarray(_cells_in(alpha, self.N)), 2 - c).T

    def flux_divergence(self, flux: np.ndarray) -> np.ndarray:
        """div j per cell [1/s] of a cell-centred volume flux j (nx, ny, nz, 3) [m/s] (`PisoSolver.flux_divergence`)."""
        return self.solver.flux_divergence(_vectors_in(flux, self.N)).T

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
        """Advance by dt (`PisoSolver.step`); every field in the box's axes: alpha, alpha_old, ksl, ddt_eps
        (nx, ny, nz), us, f_expl (nx, ny, nz, 3). A field in blockMesh order (Fortran-ordered) is read
        without a copy."""

        def cells(x: np.ndarray | None) -> np.ndarray | None:
            return None if x is None else _cells_in(x, self.N)

        def vectors(v: np.ndarray | None) -> np.ndarray | None:
            return None if v is None else _vectors_in(v, self.N)

        return self.solver.step(
            cells(alpha),
            None if alpha_old is None or alpha_old is alpha else cells(alpha_old),  # None: alpha itself
            ksl=cells(ksl),
            us=vectors(us),
            f_expl=vectors(f_expl),
            ddt_eps=cells(ddt_eps),
        )

    # ---------------------------------------------------------------- coupling fields
    def grad_p(self) -> np.ndarray:
        """Cell gradient of the kinematic pressure, (nx, ny, nz, 3) [m/s^2] (`PisoSolver.grad_p`)."""
        return _vectors_out(self.solver.grad_p())

    def div_tau(self) -> np.ndarray:
        """div(tau) at cell centres, (nx, ny, nz, 3) [N/m^3] (`PisoSolver.div_tau`)."""
        return _vectors_out(self.solver.div_tau())

    # ---------------------------------------------------------------- OpenFOAM output
    def write_openfoam(self, time_dir: Path | str, write_rho: bool = True) -> list[Path]:
        """Write U, p, voidfraction, Us, Ksl (and rho) as OpenFOAM volFields into time_dir (`openfoam`)."""
        time_dir = Path(time_dir)
        time_dir.mkdir(parents=True, exist_ok=True)
        fields = {"U": self.u, "p": self.p, "voidfraction": self.alpha, "Us": self.us, "Ksl": self.ksl}
        if write_rho:
            fields["rho"] = np.full(self.N, self.rho)
        return [openfoam.write_field(time_dir, name, np.asarray(v, float), self.bc) for name, v in fields.items()]
