"""Run the DPMFoam equivalent of our IM case (make_case.py) and time it.

`run_dpmfoam(out)` runs blockMesh and DPMFoam serially in the case `out`,
checks from log.DPMFoam that the run reached its end time with every injected
parcel still in the domain, and returns DPMFoam's wall time [s].

    .venv/bin/python benchmarks/dpmfoam/run.py [--end-time 0.02] [--keep DIR] [--repeat K]

renders `presets.preset("inertial", "M", 10)` in a temporary directory,
builds its packing with LIGGGHTS (about 1.5 min), writes the DPMFoam case,
runs it for --end-time simulated seconds and prints the wall time, the
parcels at the end and the DEM (collision) steps per second; then the
built-in coupler on the same packing for the same time, and the ratio.
With --repeat K, K such pairs (the built-in first in each, so that the two
runs of a pair follow each other) and the median ratio: on a CPU whose speed
drifts between runs one pair does not give the ratio.
"""

from __future__ import annotations

import argparse
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from make_case import make_dpmfoam_case

from cfdem_collapse.case.render import render_case
from cfdem_collapse.run.solver_env import run_foam
from cfdem_collapse.scene import presets

LOG = "log.DPMFoam"


@dataclass(frozen=True)
class DPMFoamLog:
    """What log.DPMFoam says about a finished run."""

    finished: bool  # "End" printed
    end_time: float  # last "Time = "
    cfd_steps: int
    collision_steps: int  # sum over CFD steps of the move-collide sub-cycles (1 when not printed)
    max_subcycles: int
    parcels_injected: int
    parcels_end: int
    parcels_escaped: int  # parcel fate "escape" counts at the end (system + patches)
    execution_time: float  # DPMFoam's own ExecutionTime (CPU) at the end
    clock_time: float  # DPMFoam's own ClockTime at the end


def parse_log(log: Path) -> DPMFoamLog:
    """Parse a DPMFoam (v1912) log: time steps, collision sub-cycles, parcel counts."""
    text = Path(log).read_text()
    steps = re.split(r"^Time = ", text, flags=re.MULTILINE)[1:]
    times = [float(s.split()[0]) for s in steps]
    subcycles = []
    for s in steps:
        m = re.search(r"^\s+(\d+) move-collide subCycles", s, flags=re.MULTILINE)
        subcycles.append(int(m.group(1)) if m else 1)
    last = steps[-1] if steps else ""
    parcels = re.findall(r"Current number of parcels\s+=\s+(\d+)", last)
    escaped = sum(int(n) for n in re.findall(r"- escape\s+=\s+(\d+),", last))
    clocks = re.findall(r"ExecutionTime = ([\d.eE+-]+) s\s+ClockTime = ([\d.eE+-]+) s", text)
    return DPMFoamLog(
        finished=bool(re.search(r"^End\s*$", text, flags=re.MULTILINE)),
        end_time=times[-1] if times else 0.0,
        cfd_steps=len(steps),
        collision_steps=sum(subcycles),
        max_subcycles=max(subcycles, default=0),
        parcels_injected=sum(int(n) for n in re.findall(r"Added (\d+) new parcels", text)),
        parcels_end=int(parcels[-1]) if parcels else 0,
        parcels_escaped=escaped,
        execution_time=float(clocks[-1][0]) if clocks else 0.0,
        clock_time=float(clocks[-1][1]) if clocks else 0.0,
    )


def _end_time(out: Path) -> float:
    m = re.search(r"^endTime\s+([^;]+);", (out / "system" / "controlDict").read_text(), flags=re.MULTILINE)
    assert m, "no endTime in system/controlDict"
    return float(m.group(1))


def run_dpmfoam(out: Path) -> float:
    """blockMesh + DPMFoam (serial) in `out`; DPMFoam's wall time [s].

    Raises RuntimeError unless DPMFoam exited 0, printed End at the case's endTime and
    kept every injected parcel (none escaped, none lost in tracking).
    """
    out = Path(out)
    mesh = run_foam(["blockMesh"], out)
    (out / "log.blockMesh").write_text(mesh.stdout + mesh.stderr)
    if mesh.returncode != 0:
        raise RuntimeError(f"blockMesh failed in {out}:\n{mesh.stdout[-2000:]}{mesh.stderr[-2000:]}")
    start = time.perf_counter()
    proc = run_foam(["DPMFoam"], out, timeout=None)
    wall = time.perf_counter() - start
    (out / LOG).write_text(proc.stdout + proc.stderr)
    log = parse_log(out / LOG)
    end_time = _end_time(out)
    problems = []
    if proc.returncode != 0:
        problems.append(f"exit status {proc.returncode}")
    if not log.finished or log.end_time < end_time * (1.0 - 1e-6):
        problems.append(f"stopped at t = {log.end_time:g} s of {end_time:g} s")
    if log.parcels_injected == 0 or log.parcels_end != log.parcels_injected or log.parcels_escaped:
        problems.append(
            f"parcels: {log.parcels_injected} injected, {log.parcels_end} at the end, {log.parcels_escaped} escaped"
        )
    if problems:
        raise RuntimeError(f"DPMFoam in {out}: " + "; ".join(problems) + f"\n{proc.stderr[-2000:]}")
    return wall


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--end-time", type=float, default=0.02, help="simulated time [s] (default 0.02)")
    parser.add_argument("--keep", type=Path, help="build everything in this directory and keep it")
    parser.add_argument("--repeat", type=int, default=1, help="pairs of runs, the median ratio printed (default 1)")
    args = parser.parse_args(argv)
    scene = presets.preset("inertial", "M", 10)
    with tempfile.TemporaryDirectory(prefix="dpmfoam_bench.") as tmp:
        root = args.keep if args.keep else Path(tmp)
        case = root / "IM"
        if not (case / "DEM" / "post" / "packing.restart").is_file():
            render_case(scene, case)
            print(f"building the packing of {scene.name} (LIGGGHTS, in.liggghts_init) ...", flush=True)
            with open(case / "DEM" / "log.init", "w") as log:
                subprocess.run(
                    ["liggghts", "-in", "in.liggghts_init"],
                    cwd=case / "DEM",
                    stdin=subprocess.DEVNULL,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    check=True,
                )
        ratios = [_pair(scene, case, root, args.end_time) for _ in range(args.repeat)]
        if args.repeat > 1:
            print(f"median of {args.repeat} pairs: DPMFoam / built-in = {statistics.median(ratios):.2f}")


def _pair(scene, case: Path, root: Path, end_time: float) -> float:
    """The built-in coupler, then DPMFoam, on the case's packing for end_time; prints both, returns their ratio."""
    out = root / "dpmfoam"
    if out.exists():
        shutil.rmtree(out)
    make_dpmfoam_case(case, out, end_time)
    ours = run_builtin(scene, case, root / "builtin", end_time)
    print(f"running DPMFoam in {out} for {end_time:g} s ...", flush=True)
    wall = run_dpmfoam(out)
    log = parse_log(out / LOG)
    our_steps = log.end_time / scene.dt
    print(
        f"DPMFoam: {log.end_time:.6g} s simulated in {wall:.2f} s wall "
        f"({log.cfd_steps} CFD steps of {scene.numerics.coupling_interval * scene.dt:.4g} s)"
    )
    print(f"parcels: {log.parcels_end} at the end ({log.parcels_injected} injected, {log.parcels_escaped} escaped)")
    print(
        f"DEM (collision) steps: {log.collision_steps} ({log.collision_steps / log.cfd_steps:.2f} per CFD step, "
        f"max {log.max_subcycles}): {log.collision_steps / wall:.1f} DEM steps/s"
    )
    print(
        f"same simulated time in our DEM steps ({scene.dt:.4g} s): {our_steps:.0f}, "
        f"i.e. {our_steps / wall:.1f} of our DEM steps per wall second"
    )
    print(
        f"built-in coupler, same grains and simulated time: {ours:.2f} s wall; DPMFoam / built-in = {wall / ours:.2f}"
    )
    return wall / ours


def run_builtin(scene, case: Path, out: Path, end_time: float) -> float:
    """Wall time of our coupler's loop (its log's clock) on the same packing for end_time."""
    if out.exists():
        shutil.rmtree(out)
    render_case(scene.replace(numerics={"end_time": end_time}), out)
    (out / "DEM/post").mkdir(parents=True)
    shutil.copy(case / "DEM/post/packing.restart", out / "DEM/post/packing.restart")
    collapse = str(Path(sys.executable).with_name("collapse"))
    subprocess.run([collapse, "run", str(out), "--engine", "builtin"], check=True, capture_output=True)
    return float(re.findall(r"wall (\S+) s", (out / "logs/coupler.log").read_text())[-1])


if __name__ == "__main__":
    main()
