"""Verification of the built-in CFD-DEM coupler on the real LIGGGHTS library.

Each test builds a small LIGGGHTS scene (hosted in-process), a FluidSolver on
a box mesh, and couples them with `Coupler`, the same object the collapse
runs use. References are integrated or computed here.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cfdem_collapse.coupler import models
from cfdem_collapse.coupler.dem_library import Liggghts
from cfdem_collapse.coupler.engine import Coupler
from cfdem_collapse.coupler.fluid import Boundaries, FluidSolver
from cfdem_collapse.coupler.models import BoxMesh

G = 9.81


def sphere_script(box: tuple[float, float, float], position: tuple[float, float, float], d: float, rho_p: float,
                  dt: float, interval: int) -> str:  # fmt: skip
    """One free sphere with the coupling fixes, as a coupled in.liggghts_run would define them."""
    L, H, W = box
    return f"""
units si
atom_style granular
atom_modify map array
boundary f f p
newton off
communicate single vel yes
region box block 0 {L} 0 {H} 0 {W} units box
create_box 1 box
neighbor {d} bin
soft_particles yes
fix m1 all property/global youngsModulus peratomtype 5e6
fix m2 all property/global poissonsRatio peratomtype 0.45
fix m3 all property/global coefficientRestitution peratomtypepair 1 0.3
fix m4 all property/global coefficientFriction peratomtypepair 1 0.5
pair_style gran model hertz tangential history
pair_coeff * *
timestep {dt}
create_atoms 1 single {position[0]} {position[1]} {position[2]} units box
set atom 1 diameter {d} density {rho_p}
fix grav all gravity {G} vector 0 -1 0
fix integr all nve/sphere
fix cfd all couple/cfd couple_every {interval} mpi
fix cfd2 all couple/cfd/force/implicit
run 0
"""


def settle(tmp_path: Path, d: float, rho_p: float, rho_f: float, nu: float, t_end: float,
           dt_dem: float = 1e-5, interval: int = 100) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Times and vertical velocities of one sphere settling from rest in a quiescent box (coupled)."""
    mesh = BoxMesh(4, 20, 4, 2.5e-3)  # settlingTestMPI's mesh: 10 x 50 x 10 mm, 2.5 mm cells
    box = (mesh.nx * mesh.h, mesh.ny * mesh.h, mesh.nz * mesh.h)
    script = tmp_path / "in.settle"
    script.write_text(sphere_script(box, (box[0] / 2, 0.045, box[2] / 2), d, rho_p, dt_dem, interval))
    fluid = FluidSolver((mesh.nx, mesh.ny, mesh.nz), mesh.h, nu, rho_f, dt_dem * interval, Boundaries.scene_box())
    coupler = Coupler(fluid, mesh, rho_f, nu, alpha_min=0.3)
    times, vy = [0.0], [0.0]
    with Liggghts(cwd=tmp_path, log=tmp_path / "screen.log") as dem:
        dem.file(script)
        dem.run(0)
        for k in range(round(t_end / (dt_dem * interval))):
            state = coupler.exchange(dem.positions(), dem.velocities(), dem.radii())
            dem.set_coupling(state.force, state.k, state.uf)
            coupler.fluid_step(state)
            dem.run(interval)
            times.append((k + 1) * dt_dem * interval)
            vy.append(dem.velocities()[0, 1])
    return np.array(times), np.array(vy)


def difelice_ode(d: float, rho_p: float, rho_f: float, nu: float, t: np.ndarray) -> np.ndarray:
    """m dv/dt = -(m - rho_f V) g + K(v) (0 - v): Di Felice drag at eps = 1, quiescent fluid."""
    volume = math.pi / 6 * d**3
    mass = rho_p * volume

    def rhs(_t: float, v: np.ndarray) -> list[float]:
        k = models.difelice_coefficient(np.array([d]), np.array([1.0]), np.array([[0, v[0], 0]]), rho_f, nu)[0]
        return [(-(mass - rho_f * volume) * G - k * v[0]) / mass]

    return solve_ivp(rhs, (0, t[-1]), [0.0], t_eval=t, rtol=1e-10, atol=1e-12).y[0]


def test_settling_sphere_reaches_difelice_terminal_velocity(tmp_path: Path) -> None:
    """CFDEM settlingTestMPI: d = 0.1 mm, rho_p = 3000, rho_f = 10, nu = 1e-5 -> 0.1286 m/s (facts 7.1)."""
    d, rho_p, rho_f, nu = 1e-4, 3000.0, 10.0, 1e-5
    t, vy = settle(tmp_path, d, rho_p, rho_f, nu, t_end=0.15)
    reference = difelice_ode(d, rho_p, rho_f, nu, t)
    assert reference[-1] == pytest.approx(-0.1286, abs=5e-4)
    assert vy[-1] == pytest.approx(reference[-1], rel=0.02)
    # The transient too, once past the first response time.
    late = t > 0.03
    assert np.allclose(vy[late], reference[late], rtol=0.02)


def test_creeping_sphere_reaches_stokes_velocity(tmp_path: Path) -> None:
    """Re_p ~ 1e-3: the terminal velocity is Stokes' divided by 0.96, Di Felice's Re -> 0 limit (facts 3)."""
    d, rho_p, rho_f, nu = 1e-4, 3000.0, 1000.0, 1e-4  # mu = 0.1 Pa s
    stokes = (rho_p - rho_f) * G * d**2 / (18 * nu * rho_f)
    t, vy = settle(tmp_path, d, rho_p, rho_f, nu, t_end=0.002, dt_dem=1e-6, interval=10)
    assert stokes * d / nu < 1e-3
    assert -vy[-1] == pytest.approx(stokes / 0.96, rel=0.02)
