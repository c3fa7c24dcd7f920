"""What the study layer costs, and what the local pool gains: four equal dry members three ways.

The members: FM at h_i = 6 d_p, 100x softer (E = 2.5e6 Pa, a 10x longer DEM
step), the default end time 6 t_F, seeds 1-4 (equal cost, different packings).

1. by hand, one after another: `collapse run --scene M.toml --out DIR` then `collapse analyze DIR` per member;
2. `collapse study run SPEC --jobs 1` (renders, runs, analyses, writes study.csv/parquet);
3. `collapse study run SPEC --jobs 2` on the 2 cores.

Prints the wall times, the overhead (2) / (1) - 1 (target <= 2%) and the
pool's speed-up (3) / (2) (target <= 0.6), with the load average before and
after (the machine is shared: run it when it is quiet).

    .venv/bin/python benchmarks/bench_study_overhead.py
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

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


def main() -> None:
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        spec_file = tmp / "bench.toml"
        spec_file.write_text(SPEC)
        by_hand = []
        for member in expand(parse_spec(SPEC, spec_file)):
            assert member.scene is not None
            scene_file = tmp / f"{member.id}.toml"
            scene_file.write_text(member.scene.to_toml())
            case = str(tmp / "hand" / member.id)
            by_hand += [[COLLAPSE, "run", "--scene", str(scene_file), "--out", case], [COLLAPSE, "analyze", case]]
        hand = timed(*by_hand)
        serial = timed([COLLAPSE, "study", "run", str(spec_file), "--out", str(tmp / "serial"), "--jobs", "1"])
        pool = timed([COLLAPSE, "study", "run", str(spec_file), "--out", str(tmp / "pool"), "--jobs", "2"])
    load_after = os.getloadavg()
    print(f"4 members by hand {hand:.1f} s, study --jobs 1 {serial:.1f} s, study --jobs 2 {pool:.1f} s")
    print(f"study overhead {100 * (serial / hand - 1):+.1f}% (target <= 2%)")
    print(f"--jobs 2 / --jobs 1 = {pool / serial:.3f} (target <= 0.6) on {os.cpu_count()} cores")
    print(f"load average (1, 5, 15 min) before {load_before}, after {load_after}")


if __name__ == "__main__":
    main()
