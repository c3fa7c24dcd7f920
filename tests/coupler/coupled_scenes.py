"""Small coupled scenes of the verification tests, run in the test process or on MPI ranks.

`on_ranks(1, ...)` calls the scene here; `on_ranks(n, ...)` runs it under
``mpirun -np n python -m mpi4py tests/coupler/coupled_scenes.py SCENE OUT KWARGS`` (LIGGGHTS'
own domain decomposition over the ranks, the same `Coupler` as the collapse runs) and reads back
what rank 0 saved. A scene returns global quantities (summed over the ranks), so its assertions
are the same at every rank count.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from cfdem_collapse.case.cfd import cfd_plan
from cfdem_collapse.coupler.dem_library import Liggghts
from cfdem_collapse.coupler.engine import Coupler, z_split
from cfdem_collapse.coupler.fluid import FluidSolver
from cfdem_collapse.coupler.models import BoxMesh
from cfdem_collapse.coupler.settings import CouplingSettings
from cfdem_collapse.run.solver_env import mpi_env
from cfdem_collapse.scene.definition import Scene
from tests.conftest import granular_box, hertz

G = 9.81
ROOT = Path(__file__).resolve().parents[2]


def sphere_script(
    box: tuple[float, float, float],
    position: tuple[float, float, float],
    d: float,
    rho_p: float,
    dt: float,
    interval: int,
) -> str:
    """One free sphere with the coupling fixes, as a coupled in.liggghts_run would define them."""
    return (
        granular_box(box, neighbor=d)
        + "soft_particles yes\n"
        + hertz(dt, 5e6, 0.45, 0.3)
        + f"""create_atoms 1 single {position[0]} {position[1]} {position[2]} units box
set atom 1 diameter {d} density {rho_p}
fix grav all gravity {G} vector 0 -1 0
fix integr all nve/sphere
fix cfd all couple/cfd couple_every {interval} mpi
fix cfd2 all couple/cfd/force/implicit
run 0
"""
    )


def _sum(comm: Any, value: float) -> float:
    return value if comm is None else comm.allreduce(value)


def _max(comm: Any, value: float) -> float:
    return value if comm is None else comm.allreduce(value, op=_mpi().MAX)


def _mpi() -> Any:
    from mpi4py import MPI

    return MPI


def settle(
    folder: Path,
    d: float,
    rho_p: float,
    rho_f: float,
    nu: float,
    t_end: float,
    dt_dem: float = 1e-5,
    interval: int = 100,
    comm: Any = None,
    buoyancy: bool = True,
) -> dict[str, np.ndarray]:
    """Times and vertical velocities of one sphere settling from rest in a quiescent box (coupled; ``buoyancy``:
    with the Archimedes force model)."""
    mesh = BoxMesh(4, 20, 4, 2.5e-3)  # settlingTestMPI's mesh: 10 x 50 x 10 mm, 2.5 mm cells
    box = (mesh.nx * mesh.h, mesh.ny * mesh.h, mesh.nz * mesh.h)
    script = folder / "in.settle"
    if comm is None or comm.rank == 0:
        script.write_text(sphere_script(box, (box[0] / 2, 0.045, box[2] / 2), d, rho_p, dt_dem, interval))
    if comm is not None:
        comm.Barrier()
    settings = CouplingSettings(rho_f=rho_f, nu=nu, dt=dt_dem * interval, alpha_min=0.3, buoyancy=buoyancy)
    fluid = FluidSolver.from_settings((mesh.nx, mesh.ny, mesh.nz), mesh.h, settings)
    coupler = Coupler(fluid, mesh, settings, comm=comm)
    times, vy = [0.0], [0.0]
    with Liggghts(cwd=folder, log=folder / "screen.log", comm=comm) as dem:
        dem.file(script)
        dem.run(0)
        for k in range(round(t_end / (dt_dem * interval))):
            coupler.advance(dem, interval)
            times.append((k + 1) * dt_dem * interval)
            vy.append(_sum(comm, float(dem.velocities()[:, 1].sum())))  # the one sphere, on whichever rank
    return {"t": np.array(times), "vy": np.array(vy)}


def gated_bed(case: Path, n_steps: int = 100, comm: Any = None) -> dict[str, float]:
    """A packed column held by its gate in quiescent water, integration off; the coupling's sums after n_steps."""
    scene = Scene.load(case / "scene.toml")
    ctx = cfd_plan(scene)
    mesh = BoxMesh(ctx.nx, ctx.ny, ctx.nz, ctx.cell_size)
    settings = CouplingSettings.from_plan(ctx)
    fluid = FluidSolver.from_settings((mesh.nx, mesh.ny, mesh.nz), mesh.h, settings)
    coupler = Coupler(fluid, mesh, settings, comm=comm)
    processors = None if comm is None else z_split(comm.size, mesh.nz)
    log = case / f"screen{'' if comm is None else comm.size}.log"
    with Liggghts(cwd=case / "CFD", log=log, comm=comm) as dem:
        dem.file("../DEM/in.liggghts_run", processors=processors)
        dem.command(f"fix gate flowing wall/gran model hertz tangential history primitive type 1 xplane {scene.l_i}")
        dem.command("unfix integr")
        dem.run(0)
        for _ in range(n_steps):
            state = coupler.advance(dem, ctx.coupling_interval)
        grains = dem.types() == 1
        v = dem.velocities()[grains]
        volume = 4 / 3 * np.pi * dem.radii()[grains] ** 3
        force, k, uf = dem.fix_array("dragforce")[grains], dem.fix_vector("Ksl")[grains], dem.fix_array("uf")[grains]
        n_local = dem.n_local
    assert coupler.last_report is not None
    return {
        "n_grains": _sum(comm, float(grains.sum())),
        "n_local_min": -_max(comm, -float(n_local)),
        "u_max": float(np.abs(fluid.u).max()),
        "v_max": _max(comm, float(np.abs(v).max(initial=0.0))),
        "continuity": coupler.last_report.continuity_error,
        "fluid_force_y": _sum(comm, float(np.sum(force[:, 1] + k * (uf[:, 1] - v[:, 1])))),
        "archimedes": _sum(comm, float(np.sum(ctx.rho_f * volume * G))),
        "buoyant_weight": _sum(comm, float(np.sum((scene.particles.rho_p - ctx.rho_f) * volume * G))),
        "eps_min": float(state.eps.min()),
        "eps_max": float(state.eps.max()),
    }


SCENES = {"settle": settle, "gated_bed": gated_bed}


def on_ranks(n_ranks: int, scene: str, folder: Path, timeout: float = 600, **kwargs: Any) -> dict[str, Any]:
    """Run SCENES[scene](folder, **kwargs) on n_ranks MPI ranks (in this process for 1)."""
    if n_ranks == 1:
        return SCENES[scene](folder, **kwargs)
    out = folder / f"{scene}.np{n_ranks}.npz"
    argv = ["mpirun", "-np", str(n_ranks), sys.executable, "-m", "mpi4py", __file__, scene, str(folder), str(out)]
    env = mpi_env({**mpi_env(), "PYTHONPATH": str(ROOT), "OMPI_MCA_mpi_yield_when_idle": "1"})
    result = subprocess.run(
        [*argv, json.dumps(kwargs)], cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout
    )
    assert result.returncode == 0, (result.stdout + result.stderr)[-3000:]
    with np.load(out) as data:
        return {k: data[k] for k in data.files}


def main() -> None:
    scene, folder, out, kwargs = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3]), json.loads(sys.argv[4])
    comm = _mpi().COMM_WORLD
    result = SCENES[scene](folder, comm=comm, **kwargs)
    if comm.rank == 0:
        np.savez(out, **result)


if __name__ == "__main__":
    main()
