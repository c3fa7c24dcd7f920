"""What the study layer costs, and what the local pool gains: four equal dry members three ways.

The members: FM at h_i = 6 d_p, 100x softer (E = 2.5e6 Pa, a 10x longer DEM
step), the default end time 6 t_F, seeds 1-4 (equal cost, different packings).

1. by hand, one after another: `collapse run --scene M.toml --out DIR` then `collapse analyze DIR` per member;
2. the study with --jobs 1 (run_study in this process: renders, runs, analyses, writes study.csv/parquet);
3. `collapse study run SPEC --jobs 2` on the 2 cores.

The three alternate for --rounds rounds (default 2) and each keeps its best
time, so that a load spike on a shared machine hits one sample, not the ratio.
Prints the wall times, the overhead (2) / (1) - 1 (target <= 2%) and the
pool's speed-up (3) / (2) (target <= 0.6), with the load average before and
after (run it when the machine is quiet). On a loaded machine the wall-time
ratio is noisy, so the study's own CPU time is printed too (time.process_time
of this process during (2): the orchestration alone, its members being child
processes) as a fraction of (1): a load-independent bound on what the layer adds.

    .venv/bin/python benchmarks/bench_study_overhead.py [--rounds 2]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rich.console import Console

from cfdem_collapse.study.execute import StudyOptions, run_study
from cfdem_collapse.study.members import expand
from cfdem_collapse.study.spec import parse_spec

COLLAPSE = str(Path(sys.executable).with_name("collapse"))
SPEC = """\
name = "bench"
[base]
regime = "free-fall"
size = "M"
resolution = 6
[set]
particles.youngs_modulus = 2.5e6
[axes]
numerics.seed = [1, 2, 3, 4]
"""


def timed(*argvs: list[str]) -> float:
    start = time.perf_counter()
    for argv in argvs:
        subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def by_hand_commands(tmp: Path, spec_file: Path, out: Path) -> list[list[str]]:
    """What a user types for each member: run its scene into a case folder, then analyse it."""
    commands = []
    for member in expand(parse_spec(SPEC, spec_file)):
        assert member.scene is not None
        scene_file = tmp / f"{member.id}.toml"
        scene_file.write_text(member.scene.to_toml())
        case = str(out / member.id)
        commands += [[COLLAPSE, "run", "--scene", str(scene_file), "--out", case], [COLLAPSE, "analyze", case]]
    return commands


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=2)
    rounds = parser.parse_args().rounds
    load_before = os.getloadavg()
    hand, serial, pool, cpu = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        spec_file = tmp / "bench.toml"
        spec_file.write_text(SPEC)
        study = [COLLAPSE, "study", "run", str(spec_file), "--out"]
        for i in range(rounds):
            hand.append(timed(*by_hand_commands(tmp, spec_file, tmp / f"hand{i}")))
            wall, cpu_start = time.perf_counter(), time.process_time()
            run_study(
                parse_spec(SPEC, spec_file), tmp / f"serial{i}", StudyOptions(jobs=1), console=Console(quiet=True)
            )
            serial.append(time.perf_counter() - wall)
            cpu.append(time.process_time() - cpu_start)
            pool.append(timed([*study, str(tmp / f"pool{i}"), "--jobs", "2"]))
    load_after = os.getloadavg()
    h, s, p = min(hand), min(serial), min(pool)
    print(f"4 members, best of {rounds}: by hand {h:.1f} s, study --jobs 1 {s:.1f} s, study --jobs 2 {p:.1f} s")
    print(f"  all samples: by hand {hand}, --jobs 1 {serial}, --jobs 2 {pool}")
    print(f"study overhead {100 * (s / h - 1):+.1f}% (target <= 2%)")
    print(f"study process CPU {min(cpu):.2f} s = {100 * min(cpu) / h:.2f}% of the by-hand wall time")
    print(f"--jobs 2 / --jobs 1 = {p / s:.3f} (target <= 0.6) on {os.cpu_count()} cores")
    print(f"load average (1, 5, 15 min) before {load_before}, after {load_after}")


if __name__ == "__main__":
    main()
