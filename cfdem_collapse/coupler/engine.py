"""The built-in CFD-DEM coupling loop: cfdemSolverPiso's algorithm with LIGGGHTS in-process.

One CFD step per coupling interval, in the order of cfdemSolverPiso.C (``particleCloud.evolve``
before the PISO loop):

1. read x, v, radius of LIGGGHTS' own per-atom arrays (state at t_k; views, no copies);
2. the exchange (`exchange.Exchange`): voidfraction (divided, alphaMin), Di Felice K_i on the slip
   u_f - v_i with the fluid of t_k (DiFeliceDrag.C; divided by eps under modelType B), written in
   place as the ``Ksl`` and ``uf`` of ``couple/cfd/force/implicit`` (fix_cfd_coupling_force_implicit.cpp:
   K_i (u_f - v) with the current v at every DEM step, stable whatever tau_p / T_c), gradP, viscous
   and Archimedes forces as its explicit ``dragforce`` (gradPForce.C, viscForce.C, Archimedes.C;
   Archimedes alone under modelType B, whose fluid has -grad p for -eps grad p), and the cell sums
   K_sl = sum_i w_ic K_i / V_c and Us_K (the K-weighted particle velocity);
3. the fluid step t_k -> t_k+1 with the implicit momentum source -K_sl (U - Us_K), so that the fluid
   loses exactly the momentum the grains gain (implicitCouple.C builds K_sl from force magnitudes;
   the two agree when the slips in a cell are aligned), and d(alpha_f)/dt in its continuity equation
   as couplingProperties' useDDTvoidfraction says (the scene's fluid.ddt_voidfraction): ``a``, the
   divergence of the grains' volume flux j_s = sum_i w_ic V_i v_i / V_c (J19 eq. C.1b, since
   d(alpha_f)/dt = -d(alpha_s)/dt = div j_s), ``b`` the change of the voidfraction over the step, or
   ``off``; the log's ``continuity`` is the residual as solved, next to the mean |d(alpha_f)/dt|;
4. LIGGGHTS runs couplingInterval steps (``run N pre no``, its own dumps and restarts).

Steps 3 and 4 read only what step 2 wrote and write disjoint data (the fluid its own fields, LIGGGHTS
its atoms), so on one rank by default the fluid step, and the u, grad p, div tau of t_k+1 that the next exchange
reads, run on a thread of their own while LIGGGHTS runs (``CFDEM_COLLAPSE_OVERLAP=off``: one after
the other): a coupling step then costs exchange + max(DEM, fluid) on two cores, with the sequential
order's results bit for bit. On several ranks the default is the sequential order (`OVERLAP_ENV`:
``on`` overlaps there too, with the same results): the DEM's ranks step in lockstep, so a fluid thread
beside rank 0's DEM holds every rank back. LIGGGHTS, called through ctypes, releases the GIL while it runs, and so do
the fluid step's compiled stages (`fluid.stages`).

On MPI ranks (``mpirun -np N python -m mpi4py -m cfdem_collapse.coupler CASE``) LIGGGHTS runs its own
domain decomposition on the N ranks (``lammps_open`` with the world communicator); the DEM script's
processor grid is replaced by a split of the periodic width z, ``1 1 N`` (the fluid is not decomposed
here and LIGGGHTS 3.8 has no ``balance``: a z split gives every rank a slab of the whole column at all
times, where the scene's x split for decomposePar would leave the column on one rank). Each rank
deposits its own atoms; the cell sums are added over the ranks (Allreduce), and rank 0 alone solves
the fluid and broadcasts u, grad p and div tau (``CFDEM_COLLAPSE_FLUID=replicated``: every rank
solves the same fluid instead). Rank 0 writes the fluid fields and prints the progress.

At every write interval the fluid fields go to CFD/<t>/ in OpenFOAM format
(U, p, voidfraction, Us, Ksl) and LIGGGHTS writes the checkpoint
DEM/post/restart/liggghts.restartCFDEM_<t>, as cfdemSolverPiso does with
writeLiggghts' ``overwrite off``, each written under a ``.part`` name and renamed
once whole (`case.checkpoints`), so the output reads like a CFDEM run and
`--resume` restarts from the newest write time that has both, whenever the run
was killed. The newest two checkpoints are kept.
"""

from __future__ import annotations

import os
import re
import sys
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np
from foamlib import FoamFile

from cfdem_collapse.case import checkpoints, paths
from cfdem_collapse.case.cfd import cfd_plan
from cfdem_collapse.coupler.dem_library import Liggghts
from cfdem_collapse.coupler.exchange import Exchange
from cfdem_collapse.coupler.fluid import FluidSolver, StepReport
from cfdem_collapse.coupler.fluid.controls import from_fv_solution
from cfdem_collapse.coupler.models import BoxMesh
from cfdem_collapse.coupler.precompile import compile_kernels
from cfdem_collapse.coupler.settings import CouplingSettings
from cfdem_collapse.scene.definition import ContinuityForm, ModelType, Scene

__all__ = [
    "Coupler",
    "CouplingState",
    "FluidPlacement",
    "FLUID_PLACEMENT_ENV",
    "OVERLAP_ENV",
    "OVERLAP_MODES",
    "PROGRESS_LINES",
    "ProgressLines",
    "SPLIT_PREFIX",
    "StepTimes",
    "flat",
    "grid",
    "main",
    "read_split",
    "run",
    "screen_file",
    "world",
    "write_checkpoint",
    "z_split",
]

#: Where the fluid is solved on several ranks (default first): "root" (rank 0, which broadcasts u,
#: grad p, div tau; the other ranks wait, yielding their core) or "replicated" (every rank, the same
#: fluid from the same summed cell arrays, no broadcast). Measured by benchmarks/bench_coupler.py at
#: h_i = 30 d_p on 2 ranks: 40.50 ms (root) and 40.51 ms (replicated) per coupling step on a quiet
#: 2-core machine (479 and 508 ms when other jobs shared the cores).
FLUID_PLACEMENT_ENV = "CFDEM_COLLAPSE_FLUID"


class FluidPlacement(StrEnum):
    """Where the fluid is solved on several ranks ($CFDEM_COLLAPSE_FLUID; the first is the default)."""

    ROOT = "root"
    REPLICATED = "replicated"


#: Whether the fluid step runs beside LIGGGHTS' next couplingInterval (default first): "auto" (on one rank, not on
#: several), "on" or "off" (after the exchange, then the DEM: cfdemSolverPiso's sequential order). Same results either
#: way. On several ranks the fluid's thread shares rank 0's core with its DEM, whose lockstep partners then wait for
#: it: at h_i = 30 d_p on 2 ranks (fluid on rank 0) a coupling step took 16.99 ms beside and 15.91 ms after
#: (benchmarks/bench_coupler.py's scene, 2-core AMD EPYC, commit 56bad3b); one rank beside, 16.33 ms.
OVERLAP_ENV = "CFDEM_COLLAPSE_OVERLAP"
OVERLAP_MODES = ("auto", "on", "off")
#: The line the coupler prints at the end: wall time per coupling step of each part (benchmarks read it).
SPLIT_PREFIX = "coupling split"
#: Progress lines per run at most (besides one at every write time): a line every n_steps // PROGRESS_LINES
#: coupling steps with the largest continuity residual (and its step's d(alpha)/dt) and the largest CFL number
#: since the line before. One line per step (OpenFOAM's) made J19's viscous case, 924 036 coupling steps, write a
#: 100 MB log, which `collapse run` reads line by line for its progress (6% of a core beside the 2 ranks).
PROGRESS_LINES = 2000


@dataclass
class StepTimes:
    """Cumulative wall time (s) of the parts of the coupling steps, on this rank."""

    dem: float = 0.0  #: LIGGGHTS' run of couplingInterval steps
    exchange: float = 0.0  #: voidfraction, drag, cell sums (incl. the MPI sums)
    reduce: float = 0.0  #: the MPI sums of the exchange (part of `exchange`)
    fluid_fields: float = 0.0  #: u, grad p, div tau at the cells for the exchange
    #: rank 0's broadcast of those fields when it alone solves the fluid, on the loop's thread (with the wait of
    #: the ranks for rank 0's fluid in it)
    broadcast: float = 0.0
    fluid: float = 0.0  #: FluidSolver.step (momentum, pressure, correctors)
    #: the wait for the fluid after the DEM run, when the two overlap (fluid and fluid_fields then
    #: ran on their own thread, beside `dem`)
    wait: float = 0.0
    output: float = 0.0  #: OpenFOAM fields and LIGGGHTS checkpoints
    total: float = 0.0  #: the whole loop; total - the parts on the loop's thread = Python overhead
    #: CPU time of the loop (process time; on several ranks the largest): what the loop costs on
    #: cores of its own, where wall time also counts the waits for a core shared with other work
    cpu: float = 0.0
    steps: int = 0
    overlap: bool = False  #: the fluid ran on its own thread

    def split(self) -> str:
        """One line: milliseconds per coupling step of each part, the overhead, the total and the CPU time."""
        n = max(self.steps, 1)
        parts = {
            "dem": self.dem,
            "exchange": self.exchange,
            "reduce": self.reduce,
            "fluid_fields": self.fluid_fields,
            "broadcast": self.broadcast,
            "fluid": self.fluid,
            "wait": self.wait,
            "output": self.output,
        }
        beside = ("reduce", "fluid_fields", "fluid") if self.overlap else ("reduce", "wait")
        overhead = self.total - sum(v for k, v in parts.items() if k not in beside)
        text = " ".join(f"{k}={1e3 * v / n:.4g}" for k, v in parts.items())
        return (
            f"{SPLIT_PREFIX} (ms per step, {self.steps} steps): {text} overhead={1e3 * overhead / n:.4g} "
            f"total={1e3 * self.total / n:.4g} cpu={1e3 * self.cpu / n:.4g} overlap={'on' if self.overlap else 'off'}"
        )


def read_split(log: str) -> dict[str, float] | None:
    """The numbers of the last `StepTimes.split` line in a coupler's log (ms per step of each part, ``cpu``, and
    ``ranks``), or None without one. The line is found wherever it starts: on several ranks, what another rank
    writes unterminated as it exits (VTK's logger, which libliggghts links, resets the terminal colour with
    ``ESC[0m``) can land in front of it."""
    lines = [line[line.index(SPLIT_PREFIX) :] for line in log.splitlines() if SPLIT_PREFIX in line]
    if not lines:
        return None
    return {k: float(v) for k, v in re.findall(r"(\w+)=([-+0-9.eE]+)(?=\s|$)", lines[-1])}


@dataclass(frozen=True)
class CouplingState:
    """The cell fields of the last exchange (flat, blockMesh order): the coupler's buffers, valid until
    the next step. The per-particle coupling (K_i, uf, dragforce) lives in LIGGGHTS' arrays: read it
    with `Liggghts.fix_vector` ("Ksl") and `Liggghts.fix_array` ("uf", "dragforce")."""

    eps: np.ndarray
    ksl: np.ndarray
    us_k: np.ndarray


def flat(field: np.ndarray) -> np.ndarray:
    """(nx, ny, nz[, 3]) -> (n_cells[, 3]) in blockMesh order (x fastest)."""
    n = field.shape[0] * field.shape[1] * field.shape[2]
    return field.reshape((n, *field.shape[3:]), order="F")


def grid(values: np.ndarray, mesh: BoxMesh) -> np.ndarray:
    """(n_cells[, 3]) in blockMesh order -> (nx, ny, nz[, 3])."""
    return values.reshape((mesh.nx, mesh.ny, mesh.nz, *values.shape[1:]), order="F")


class Coupler:
    """Couples a FluidSolver and the particles of a hosted LIGGGHTS, with the `CouplingSettings` both share.

    ``settings``: the fluid, alphaMin, the model type (the FluidSolver's must be the same), the continuity
    form (``a``: d(alpha_f)/dt = div j_s, given to the fluid step here; ``b`` and ``off``: what the
    FluidSolver was built with, see `FluidSolver.from_settings`) and the buoyancy. ``comm``: the mpi4py
    communicator LIGGGHTS runs on (None: one process). ``fluid_on_root``: only rank 0 solves the fluid
    (``fluid`` is None on the others) and broadcasts its fields; else every rank solves the same fluid
    from the same (summed) cell arrays. ``overlap``: the fluid step (and the fields of t_k+1 the next
    exchange reads) runs on a thread of its own while LIGGGHTS runs the interval (the module docstring);
    `close` (or ``with``) ends that thread.
    """

    def __init__(
        self,
        fluid: FluidSolver | None,
        mesh: BoxMesh,
        settings: CouplingSettings,
        *,
        comm: Any = None,
        fluid_on_root: bool = False,
        overlap: bool = False,
    ) -> None:
        if fluid is not None and fluid.model_type != settings.model_type:
            raise ValueError(f"model_type={settings.model_type!r}: the fluid solver runs model {fluid.model_type}")
        self.fluid, self.mesh, self.settings = fluid, mesh, settings
        #: the grains feel grad p and div tau (model A); under B they are not computed
        self.stress_forces = settings.model_type is ModelType.A
        self.solid_flux_source = settings.continuity is ContinuityForm.A
        self.comm = comm if comm is not None and comm.size > 1 else None
        self.broadcast = self.comm is not None and fluid_on_root
        rank = 0 if self.comm is None else self.comm.rank
        if (fluid is None) != (self.broadcast and rank > 0):
            raise ValueError(f"rank {rank}: the fluid solver is {'missing' if fluid is None else 'not expected'}")
        self.exchange = Exchange(mesh, settings, self.comm)
        self.fields = np.zeros((3, mesh.n_cells, 3))  # u, grad p, div tau of t_k at the cells
        self.last_report: StepReport | None = None
        self.times = StepTimes(overlap=overlap)
        self._steps = 0
        self._fields_current = False  # `fields` hold the current fluid's (set after each fluid step)
        self._thread = ThreadPoolExecutor(1, thread_name_prefix="fluid") if overlap and fluid is not None else None

    def close(self) -> None:
        """End the fluid's thread (if any)."""
        if self._thread is not None:
            self._thread.shutdown()

    def __enter__(self) -> Coupler:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _update_fluid_fields(self) -> None:
        """u, grad p, div tau of the current fluid into `fields`; under model B only u (grad p and div tau
        stay 0: no force of the grains reads them)."""
        start = time.perf_counter()
        if self.fluid is not None:
            self.fields[0] = flat(self.fluid.u)
            if self.stress_forces:
                self.fields[1] = flat(self.fluid.grad_p())
                self.fields[2] = flat(self.fluid.div_tau())
        self._fields_current = True
        self.times.fluid_fields += time.perf_counter() - start

    def _share_fluid_fields(self) -> None:
        """Rank 0 broadcasts `fields` when it alone solves the fluid."""
        if self.broadcast and self.comm is not None:
            start = time.perf_counter()
            self.comm.Bcast(self.fields, root=0)
            self.times.broadcast += time.perf_counter() - start

    def advance(self, dem: Liggghts, n_dem_steps: int) -> CouplingState:
        """One coupling step: exchange at t_k, fluid t_k -> t_k+1 (beside the DEM with ``overlap``), then
        n_dem_steps of DEM with the forces."""
        times = self.times
        if not self._fields_current:
            self._update_fluid_fields()
        self._share_fluid_fields()
        start = time.perf_counter()
        reduced = self.exchange.reduce_time
        self.exchange.compute(dem.views(), self.fields[0], self.fields[1], self.fields[2])
        times.reduce += self.exchange.reduce_time - reduced
        times.exchange += time.perf_counter() - start
        self._fields_current = False
        pending: Future[None] | None = None
        if self._thread is not None:
            pending = self._thread.submit(self._fluid_work)
        else:
            self._fluid_work()
        start = time.perf_counter()
        dem.run(n_dem_steps)
        times.dem += time.perf_counter() - start
        if pending is not None:
            start = time.perf_counter()
            pending.result()  # the fluid's exceptions surface here
            times.wait += time.perf_counter() - start
        times.steps += 1
        return CouplingState(self.exchange.eps, self.exchange.ksl, self.exchange.us_k)

    def _fluid_work(self) -> None:
        """Step 3 and the fields of its result for the next exchange."""
        self.fluid_step()
        self._update_fluid_fields()

    def fluid_step(self) -> None:
        """Step 3: advance the fluid with the implicit momentum exchange of the last exchange."""
        self._steps += 1
        if self.fluid is None:
            return
        start = time.perf_counter()
        ex = self.exchange
        eps = grid(ex.eps, self.mesh)
        self.last_report = self.fluid.step(
            alpha=eps,
            alpha_old=eps if self._steps == 1 else grid(ex.eps_previous, self.mesh),
            ksl=grid(ex.ksl, self.mesh),
            us=grid(ex.us_k, self.mesh),
            ddt_eps=self.fluid.flux_divergence(grid(ex.js, self.mesh)) if self.solid_flux_source else None,
        )
        self.times.fluid += time.perf_counter() - start


class ProgressLines:
    """The coupler's progress lines (`PROGRESS_LINES`): ``Time = t  continuity R of ddt(alpha) S  CFL C``, after every
    ``n_steps // PROGRESS_LINES`` coupling steps (every step in a shorter run), at every write time (every
    ``write_every`` steps) and at the last step, with the largest residual R since the line before (and S of its
    step) and the largest CFL number C since then."""

    def __init__(self, n_steps: int, write_every: int) -> None:
        self.n_steps, self.write_every = n_steps, write_every
        self.every = max(1, n_steps // PROGRESS_LINES)
        self._worst: StepReport | None = None
        self._cfl = 0.0

    def add(self, k: int, t: float, report: StepReport) -> str | None:
        """The line after coupling step k (0-based; it ends at simulated time t), or None when none is due."""
        if self._worst is None or report.continuity_error > self._worst.continuity_error:
            self._worst = report
        self._cfl = max(self._cfl, report.max_cfl)
        done = k + 1
        if done % self.every and done % self.write_every and done != self.n_steps:
            return None
        worst, cfl = self._worst, self._cfl
        self._worst, self._cfl = None, 0.0
        residual = f"continuity {worst.continuity_error:.3g} of ddt(alpha) {worst.ddt_eps_mean:.3g}"
        return f"Time = {t:.10g}  {residual}  CFL {cfl:.3g}"


def write_checkpoint(case: Path, t: float, fluid: FluidSolver | None, dem: Liggghts) -> None:
    """The fluid's fields (if given: rank 0's) into CFD/<t>/, then the DEM checkpoint of t; each under a
    ``.part`` name, renamed once whole (`case.checkpoints`); then all but the newest two checkpoints are removed."""
    name = checkpoints.time_name(t)
    if fluid is not None:
        part = case / "CFD" / f".{name}{checkpoints.PART}"
        fluid.write_openfoam(part)  # Us written: the drag-weighted one
        os.replace(part, case / "CFD" / name)
    checkpoint = case / checkpoints.checkpoint_at(t)
    dem.command(f"write_restart {paths.from_cfd(checkpoints.checkpoint_at(t))}{checkpoints.PART}")
    if fluid is not None:  # rank 0: LIGGGHTS has written and closed the file when the command returns
        os.replace(f"{checkpoint}{checkpoints.PART}", checkpoint)
        for old in checkpoints.superseded_checkpoints(case):
            old.unlink()


def z_split(n_ranks: int, nz: int, field: str = "--np") -> str:
    """LIGGGHTS processor grid of the built-in coupler on n_ranks: the periodic width z in n_ranks slabs.

    Each slab keeps at least one CFD cell of width (n_ranks <= nz), so that a rank's subdomain is
    wider than the neighbour cutoff of the grains (a cell is 2 d_p in the presets). ``field`` names
    where n_ranks came from, for the error.
    """
    if not 1 <= n_ranks <= nz:
        raise ValueError(
            f"{field} = {n_ranks}: the built-in coupler splits LIGGGHTS along the periodic width z, which has "
            f"nz = {nz} cells (domain.W / numerics.cell_size); use 1 <= {field} <= {nz}"
        )
    return f"1 1 {n_ranks}"


def screen_file(case: Path) -> Path:
    """LIGGGHTS' screen file of this run: logs/liggghts_coupled.screen, or liggghts_coupled.<k>.screen when k runs
    of the case have written one before (a resume; LIGGGHTS opens it with "w", which would empty the last run's),
    named as `CasePaths.log` names a command's logs."""
    k = 0
    while (path := paths.CasePaths(case).log("liggghts_coupled", k, ".screen")).exists():
        k += 1
    return path


def world() -> Any:
    """MPI_COMM_WORLD (mpi4py), of size 1 when not launched by mpirun."""
    from mpi4py import MPI

    return MPI.COMM_WORLD


def run(case: Path) -> None:
    """Run the coupled case to its end time; rank 0 prints 'Time = t' lines (progress, `PROGRESS_LINES`) to stdout."""
    case = case.resolve()
    scene = Scene.load(paths.CasePaths(case).scene)
    ctx = cfd_plan(scene)
    mesh = BoxMesh(ctx.nx, ctx.ny, ctx.nz, ctx.cell_size)
    comm = world()
    rank0 = comm.rank == 0
    ready = compile_kernels()  # from numba's cache once `make setup` has filled it
    if rank0:
        print(f"numba kernels compiled or loaded in {ready:.1f} s", flush=True)
    try:
        placement = FluidPlacement(os.environ.get(FLUID_PLACEMENT_ENV, FluidPlacement.ROOT))
    except ValueError:
        raise SystemExit(
            f"{FLUID_PLACEMENT_ENV} = {os.environ[FLUID_PLACEMENT_ENV]!r}: choose one of {'|'.join(FluidPlacement)}"
        ) from None
    on_root = placement is FluidPlacement.ROOT and comm.size > 1
    mode = os.environ.get(OVERLAP_ENV, OVERLAP_MODES[0])
    if mode not in OVERLAP_MODES:
        raise SystemExit(f"{OVERLAP_ENV} = {mode!r}: choose one of {'|'.join(OVERLAP_MODES)}")
    overlap = mode == "on" or (mode == "auto" and comm.size == 1)
    settings = CouplingSettings.from_plan(ctx)
    fluid = None
    if rank0 or not on_root:
        controls = from_fv_solution(paths.CasePaths(case).cfd / "system" / "fvSolution")  # as cfdemSolverPiso
        fluid = FluidSolver.from_settings((mesh.nx, mesh.ny, mesh.nz), mesh.h, settings, controls=controls)
    coupler = Coupler(fluid, mesh, settings, comm=comm, fluid_on_root=on_root, overlap=overlap)
    start = 0
    if os.environ.get(paths.RESUME_ENV) == "1":
        point = checkpoints.resume_point(case)  # every rank, before rank 0 moves anything
        if point is None:
            raise SystemExit(f"{case}: nothing to resume (no write time with both its CFD fields and DEM checkpoint)")
        if rank0:
            _, moved = checkpoints.prepare_resume(case, scene.dt) or (point, [])
            print(f"resuming at t = {point.time:g} s ({point.checkpoint.name}); set aside: {len(moved)}", flush=True)
        comm.Barrier()  # the checkpoint is in place before LIGGGHTS reads it
        if fluid is not None:
            u = np.asarray(FoamFile(point.fields / "U")["internalField"], dtype=float)
            fluid.set_velocity(grid(u, mesh))
        start = round(point.time / ctx.dt)
    n_steps, every, interval = ctx.n_cfd_steps, ctx.write_every_cfd_steps, ctx.coupling_interval
    processors = None if comm.size == 1 else z_split(comm.size, mesh.nz)
    times = coupler.times
    log = comm.bcast(screen_file(case) if rank0 else None)
    with coupler, Liggghts(cwd=case / "CFD", log=log, comm=comm if comm.size > 1 else None) as dem:
        dem.file(ctx.liggghts_path, processors=processors)
        dem.run(0)
        clock, cpu = time.perf_counter(), time.process_time()
        progress = ProgressLines(n_steps, every)
        for k in range(start, n_steps):
            coupler.advance(dem, interval)
            t = (k + 1) * ctx.dt
            report = coupler.last_report
            if rank0 and report is not None and (line := progress.add(k, t, report)) is not None:
                print(f"{line}  wall {time.perf_counter() - clock:.1f} s", flush=True)
            if (k + 1) % every == 0 or k + 1 == n_steps:
                written = time.perf_counter()
                write_checkpoint(case, t, fluid if rank0 else None, dem)
                dem.compact_screen()  # LIGGGHTS' screen keeps a thermo row per write time, not four lines per step
                times.output += time.perf_counter() - written
            times.total = time.perf_counter() - clock
    times.cpu = time.process_time() - cpu
    if comm.size > 1:
        from mpi4py import MPI

        times.cpu = comm.allreduce(times.cpu, op=MPI.MAX)
    if rank0:
        print(f"{times.split()} ranks={comm.size} fluid={placement if comm.size > 1 else 'serial'}", flush=True)
    comm.Barrier()  # the other ranks end after rank 0's last line, and what they print at exit follows it


def main(argv: list[str] | None = None) -> None:
    """`python -m cfdem_collapse.coupler CASE` (under mpirun for several ranks): `run` the case."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        raise SystemExit("usage: [mpirun -np N] python -m [mpi4py -m] cfdem_collapse.coupler CASE")
    run(Path(args[0]))
