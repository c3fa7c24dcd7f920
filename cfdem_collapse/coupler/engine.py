"""The built-in CFD-DEM coupling loop: cfdemSolverPiso's algorithm with LIGGGHTS in-process.

One CFD step per coupling interval (facts 1.1; "facts" is
../shared/reference/cfdemcoupling-facts.md):

1. read x, v, radius from LIGGGHTS (state at t_k);
2. voidfraction (divided, alphaMin) and the cell-averaged particle velocity;
3. per particle, with the fluid of t_k: Di Felice coefficient K_i on the
   slip u_f - v_i (eqs. C.10-C.12), handed to LIGGGHTS as Ksl and uf, so
   couple/cfd/force/implicit applies K_i (u_f - v) with the current v at every
   DEM step (stable whatever tau_p / T_c); gradP, viscous and Archimedes
   forces as an explicit dragforce (facts 2.3);
4. the fluid step t_k -> t_k+1 with the implicit momentum source
   -K_sl (U - Us_K), K_sl = sum_i w_ic K_i / V_c and Us_K the K-weighted particle
   velocity, so that the fluid loses exactly the momentum the grains gain
   (CFDEM's implicitCouple builds K_sl from force magnitudes, facts 4.5; the two
   agree when the slips in a cell are aligned);
5. LIGGGHTS runs couplingInterval steps (its own dumps and restarts).

At every write interval the fluid fields go to CFD/<t>/ in OpenFOAM format
(U, p, voidfraction, Us, Ksl) and LIGGGHTS writes the checkpoint
DEM/post/restart/liggghts.restartCFDEM, as cfdemSolverPiso does, so the
output reads like a CFDEM run and `--resume` restarts from the last write.
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from foamlib import FoamFile

from cfdem_collapse.case.cfd import cfd_context
from cfdem_collapse.coupler import models
from cfdem_collapse.coupler.dem_library import Liggghts
from cfdem_collapse.coupler.fluid import Boundaries, FluidSolver, StepReport
from cfdem_collapse.coupler.models import BoxMesh
from cfdem_collapse.scene.definition import Scene
from cfdem_collapse.scene.scaling import G

RESUME_ENV = "CFDEM_COLLAPSE_RESUME"
CHECKPOINT = "../DEM/post/restart/liggghts.restartCFDEM"


@dataclass(frozen=True)
class CouplingState:
    """What one exchange computed: per-particle coupling and per-cell fields (flat, blockMesh order)."""

    eps: np.ndarray
    ksl: np.ndarray
    us_k: np.ndarray
    k: np.ndarray
    uf: np.ndarray
    force: np.ndarray


def flat(field: np.ndarray) -> np.ndarray:
    """(nx, ny, nz[, 3]) -> (n_cells[, 3]) in blockMesh order (x fastest)."""
    n = field.shape[0] * field.shape[1] * field.shape[2]
    return field.reshape((n, *field.shape[3:]), order="F")


def grid(values: np.ndarray, mesh: BoxMesh) -> np.ndarray:
    """(n_cells[, 3]) in blockMesh order -> (nx, ny, nz[, 3])."""
    return values.reshape((mesh.nx, mesh.ny, mesh.nz, *values.shape[1:]), order="F")


class Coupler:
    """Couples a FluidSolver and the particles of a hosted LIGGGHTS (fluid density rho_f, viscosity nu)."""

    def __init__(self, fluid: FluidSolver, mesh: BoxMesh, rho_f: float, nu: float, alpha_min: float) -> None:
        self.fluid, self.mesh, self.alpha_min = fluid, mesh, alpha_min
        self.rho_f, self.nu = rho_f, nu
        self.eps_old: np.ndarray | None = None
        self.last_report: StepReport | None = None

    def exchange(self, x: np.ndarray, v: np.ndarray, radius: np.ndarray) -> CouplingState:
        """Steps 2-3: the coupling of the current particle state with the current fluid."""
        mesh = self.mesh
        # divided + voidfraction + cell sums as compiled passes over the (n, 29) marker cells;
        # same sums in the same order as models.divided/voidfraction/cell_sum/cell_average
        weight = 1.0 / len(models.DIVIDED_POINTS)
        volume = 4.0 / 3.0 * math.pi * radius**3
        cells, centre_cell = models.divided_cells(x, radius, mesh)
        eps = models.deposit_volume(cells, volume, weight, mesh.n_cells, mesh.cell_volume, self.alpha_min)
        inside = centre_cell >= 0
        centre = np.where(inside, centre_cell, 0)
        u_cell = flat(self.fluid.u)
        uf = np.where(inside[:, None], u_cell[centre], 0.0)
        k = models.difelice_coefficient(2 * radius, eps[centre], uf - v, self.rho_f, self.nu)
        k = np.where(inside, k, 0.0)
        grad_p, div_tau = flat(self.fluid.grad_p()), flat(self.fluid.div_tau())
        force = volume[:, None] * (-self.rho_f * grad_p[centre] + div_tau[centre])  # gradPForce + viscForce
        force[:, 1] += self.rho_f * volume * G  # Archimedes: -rho_f V g, with g = (0, -G, 0)
        force = np.where(inside[:, None], force, 0.0)
        ksum, us_k = models.deposit_weighted(cells, k, np.ascontiguousarray(v, dtype=float), weight, mesh.n_cells)
        ksl = ksum / mesh.cell_volume
        return CouplingState(eps, ksl, us_k, k, uf, force)

    def advance(self, dem: Liggghts, n_dem_steps: int) -> CouplingState:
        """One coupling step: exchange at t_k, fluid t_k -> t_k+1, then n_dem_steps of DEM with the forces."""
        state = self.exchange(dem.positions(), dem.velocities(), dem.radii())
        dem.set_coupling(state.force, state.k, state.uf)
        self.fluid_step(state)
        dem.run(n_dem_steps)
        return state

    def fluid_step(self, state: CouplingState) -> None:
        """Step 4: advance the fluid with the implicit momentum exchange."""
        eps = grid(state.eps, self.mesh)
        report = self.fluid.step(
            alpha=eps,
            alpha_old=eps if self.eps_old is None else self.eps_old,
            ksl=grid(state.ksl, self.mesh),
            us=grid(state.us_k, self.mesh),
        )
        self.eps_old = eps
        self.last_report = report


def latest_time(case: Path) -> tuple[float, Path | None]:
    best: tuple[float, Path | None] = (0.0, None)
    for path in (case / "CFD").iterdir():
        try:
            t = float(path.name)
        except ValueError:
            continue
        if path.is_dir() and t > best[0] and (path / "U").exists():
            best = (t, path)
    return best


def run(case: Path) -> None:
    """Run the coupled case to its end time, printing 'Time = t' lines (progress) to stdout."""
    case = case.resolve()
    scene = Scene.load(case / "scene.toml")
    ctx = cfd_context(scene)
    mesh = BoxMesh(ctx["nx"], ctx["ny"], ctx["nz"], ctx["cell_size"])
    fluid = FluidSolver(
        (mesh.nx, mesh.ny, mesh.nz),
        mesh.h,
        ctx["nu"],
        ctx["rho_f"],
        ctx["dt"],
        Boundaries.scene_box(),
        ddt_alpha=False,
    )
    coupler = Coupler(fluid, mesh, ctx["rho_f"], ctx["nu"], ctx["alpha_min"])
    start = 0
    if os.environ.get(RESUME_ENV) == "1":
        t0, time_dir = latest_time(case)
        if time_dir is None:
            raise SystemExit(f"{case}: nothing to resume (no CFD time directory with U)")
        u = np.asarray(FoamFile(time_dir / "U")["internalField"], dtype=float)
        fluid.set_velocity(grid(u, mesh))
        start = round(t0 / ctx["dt"])
    n_steps, every, interval = ctx["n_cfd_steps"], ctx["write_every_cfd_steps"], ctx["coupling_interval"]
    clock = time.perf_counter()
    with Liggghts(cwd=case / "CFD", log=case / "logs" / "liggghts_coupled.screen") as dem:
        dem.file("../DEM/in.liggghts_run")
        dem.run(0)
        for k in range(start, n_steps):
            coupler.advance(dem, interval)
            t = (k + 1) * ctx["dt"]
            report = coupler.last_report
            print(
                f"Time = {t:.10g}  continuity {report.continuity_error:.3g}  CFL {report.max_cfl:.3g}  "
                f"wall {time.perf_counter() - clock:.1f} s",
                flush=True,
            )
            if (k + 1) % every == 0 or k + 1 == n_steps:
                fluid.write_openfoam(case / "CFD" / f"{t:.10g}")  # Us written: the drag-weighted one
                dem.command(f"write_restart {CHECKPOINT}")


def main(argv: list[str] | None = None) -> None:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        raise SystemExit("usage: python -m cfdem_collapse.coupler CASE")
    run(Path(args[0]))
