"""The built-in coupler against CFDEMcoupling's cfdemSolverPiso on the same case: time per coupling step.

For each resolution h_i / d_p of the IM preset (E x0.01, as studies/engines.toml), one packing is built,
then the same grains are released for the same number of CFD steps by `collapse run --engine builtin`
and `collapse run --engine cfdem`, on 1 and on 2 MPI ranks (the cfdem case rendered with
numerics.n_procs = 2: decomposePar, mpirun -np 2 cfdemSolverPiso -parallel). Loop times exclude
start-up: the built-in's from its closing 'coupling split' line (wall and CPU per coupling step, and its
parts); cfdemSolverPiso's from its log: the ExecutionTime (CPU, rank 0) of its last step minus that of its
first, the ClockTime (wall, whole seconds) between its first and its last tick over the steps between them
(first to last step would be off by up to a second: 25% of a 200-step run at 20 ms per step), and its split
from CFDEMcoupling's standardClock (clockModel standardClock in the benchmark's copy of couplingProperties:
clockData/<t>/timeEval_0.txt, seconds and calls per section: LIGGGHTS, Coupling (which includes the LIGGGHTS
run), Flow). Ratios cfdem / built-in per rank count.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_engines.py [cfd_steps] [resolutions...] [--repeat=K]

--repeat=K runs K pairs per rank count, the two engines alternated, and prints the median ratios.

Needs `make cfdem`. The machine's core count and load average are printed: the 2-rank runs need the
cores to themselves.
"""

from __future__ import annotations

import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from bench_coupler import CPU, split_of  # the script's folder is on sys.path

from cfdem_collapse.case.cfd import cfd_plan
from cfdem_collapse.case.paths import PACKING
from cfdem_collapse.case.render import render_case
from cfdem_collapse.run.cfdem_build import find_solver
from cfdem_collapse.scene import presets
from cfdem_collapse.scene.definition import Scene

COLLAPSE = str(Path(sys.executable).with_name("collapse"))
YOUNGS_MODULUS = 2.5e6  # E x0.01, as studies/engines.toml
#: standardClock's sections reported (clockModel.C's names, as cfdemSolverPiso.C and cfdemCloud.C start them).
SECTIONS = ("Coupling", "LIGGGHTS", "Flow")


def scene(resolution: int, cfd_steps: int, n_procs: int) -> Scene:
    base = presets.preset("inertial", "M", resolution).replace(particles={"youngs_modulus": YOUNGS_MODULUS})
    end = cfd_steps * cfd_plan(base).dt
    return base.replace(numerics={"end_time": end, "n_frames": 2, "n_procs": n_procs})


def run(case: Path, *extra: str) -> None:
    result = subprocess.run([COLLAPSE, "run", str(case), *extra], capture_output=True, text=True)
    if result.returncode != 0:
        raise SystemExit(result.stderr[-3000:])


def builtin_ms(case: Path, cfd_steps: int) -> dict[str, float]:
    """Wall and CPU ms per coupling step of the built-in's loop, its DEM and fluid parts (bench_coupler.split_of)."""
    parts = split_of(case, cfd_steps)
    return {
        "wall": parts["total"],
        "cpu": parts[CPU],
        "DEM": parts["dem"],
        "fluid": parts["fluid"] + parts["fluid_fields"],
    }


def cfdem_ms(case: Path, cfd_steps: int) -> dict[str, float]:
    """Wall and CPU ms per CFD step of cfdemSolverPiso's loop (first to last step), and standardClock's split."""
    log = (case / "logs/cfdemSolverPiso.log").read_text()
    clocks = [(float(a), float(b)) for a, b in re.findall(r"ExecutionTime = (\S+) s\s+ClockTime = (\S+) s", log)]
    # ClockTime counts whole seconds: time the steps between its first and its last tick, not first to last step
    ticks = [k for k in range(1, len(clocks)) if clocks[k][1] > clocks[k - 1][1]]
    if len(ticks) < 2:
        raise SystemExit(f"{case}: the run is too short for ClockTime's whole seconds ({len(clocks)} steps)")
    first, last = ticks[0], ticks[-1]
    out = {
        "wall": 1e3 * (clocks[last][1] - clocks[first][1]) / (last - first),
        "cpu": 1e3 * (clocks[-1][0] - clocks[0][0]) / (len(clocks) - 1),
    }
    evals = sorted((case / "CFD/clockData").glob("*/timeEval_0.txt"), key=lambda p: float(p.parent.name))
    if evals:  # rank 0's sections: name, seconds, calls (clockModel.C)
        for name, seconds, calls in re.findall(r"^(\w+)\t(\S+)\t(\d+)", evals[-1].read_text(), re.M):
            if name in SECTIONS:
                out[name] = 1e3 * float(seconds) / int(calls)
    return out


def released(case: Path, engine: str, n_procs: int, packing: Path, cfd_steps: int) -> dict[str, float]:
    """`case` (rendered) from `packing`, run on `engine` with n_procs ranks: its ms per step (cfdemSolverPiso with
    standardClock on)."""
    (case / PACKING).parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(packing, case / PACKING)
    if engine == "cfdem":
        props = case / "CFD/constant/couplingProperties"
        props.write_text(re.sub(r"^clockModel\s+off;", "clockModel standardClock;", props.read_text(), flags=re.M))
    run(case, "--engine", engine, "--np", str(n_procs))
    return builtin_ms(case, cfd_steps) if engine == "builtin" else cfdem_ms(case, cfd_steps)


def main() -> None:
    args = [a for a in sys.argv[1:] if not a.startswith("--repeat")]
    repeats = int(next((a.split("=")[1] for a in sys.argv[1:] if a.startswith("--repeat=")), 1))
    cfd_steps = int(args[0]) if args else 200
    resolutions = [int(a) for a in args[1:]] or [10, 20]
    if find_solver() is None:
        raise SystemExit("cfdemSolverPiso is not built: `make cfdem`")
    print(f"cores {os.cpu_count()}, load average {os.getloadavg()[0]:.2f}; {cfd_steps} CFD steps, E = {YOUNGS_MODULUS}")
    with tempfile.TemporaryDirectory() as tmp:
        for r in resolutions:
            first = Path(tmp) / f"r{r}-packing"
            render_case(scene(r, cfd_steps, 1), first)
            run(first, "--engine", "builtin")  # the packing (the release not timed)
            for n in (1, 2):
                ratios = []
                for k in range(repeats):  # the engines alternated: the CPU's drift between runs enters both alike
                    rows = {}
                    for engine in ("builtin", "cfdem"):
                        case = Path(tmp) / f"r{r}-np{n}-{engine}-{k}"
                        render_case(scene(r, cfd_steps, n), case)
                        rows[engine] = released(case, engine, n, first / PACKING, cfd_steps)
                    b, c = rows["builtin"], rows["cfdem"]
                    ratios.append((c["wall"] / b["wall"], c["cpu"] / b["cpu"]))
                    print(
                        f"h_i = {r} d_p, np {n}: built-in {b['wall']:.2f} ms wall / {b['cpu']:.2f} ms CPU per step "
                        f"(DEM {b['DEM']:.2f}, fluid {b['fluid']:.2f}); cfdemSolverPiso {c['wall']:.2f} / "
                        f"{c['cpu']:.2f}" + "".join(f", {s} {c[s]:.2f}" for s in SECTIONS if s in c)
                        + f"; cfdem / built-in: wall {ratios[-1][0]:.2f}, CPU {ratios[-1][1]:.2f}",
                        flush=True,
                    )  # fmt: skip
                if repeats > 1:
                    wall, cpu = (statistics.median(x) for x in zip(*ratios, strict=True))
                    print(
                        f"h_i = {r} d_p, np {n}: median of {repeats} pairs, cfdem / built-in: "
                        f"wall {wall:.2f}, CPU {cpu:.2f}"
                    )


if __name__ == "__main__":
    main()
