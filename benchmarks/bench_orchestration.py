"""Overhead of `collapse run` over a bare `liggghts -in in.liggghts_run` on the same case.

Renders the FM preset at h_i = 10 d_p with a 0.05 s release (about 50,000
DEM steps), builds its packing once, then times, alternately and twice each,
the release run launched bare (liggghts in DEM/, output to a file) and through
`collapse run` (manifest, logs, progress parsing) on identical copies.
Prints both wall times and their ratio (best of 2 each, same process).

    .venv/bin/python benchmarks/bench_orchestration.py
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from cfdem_collapse.case.render import render_case
from cfdem_collapse.scene import presets

COLLAPSE = Path(sys.executable).with_name("collapse")


def timed(argv: list[str], cwd: Path, log: Path) -> float:
    start = time.perf_counter()
    with open(log, "w") as out:
        subprocess.run(argv, cwd=cwd, stdout=out, stderr=subprocess.STDOUT, check=True)
    return time.perf_counter() - start


def main() -> None:
    scene = presets.preset("free-fall", "M", 10).replace(numerics={"end_time": 0.05})
    with tempfile.TemporaryDirectory() as tmp:
        template = Path(tmp) / "template"
        render_case(scene, template)
        timed(["liggghts", "-in", "in.liggghts_init"], template / "DEM", Path(tmp) / "init.log")
        bare, wrapped = [], []
        for i in range(2):
            a, b = Path(tmp) / f"bare{i}", Path(tmp) / f"wrapped{i}"
            shutil.copytree(template, a)
            shutil.copytree(template, b)
            bare.append(timed(["liggghts", "-in", "in.liggghts_run"], a / "DEM", Path(tmp) / f"bare{i}.log"))
            wrapped.append(timed([str(COLLAPSE), "run", str(b)], Path(tmp), Path(tmp) / f"wrapped{i}.log"))
    print(
        f"release run, {scene.n_steps} DEM steps: bare liggghts {min(bare):.2f} s, "
        f"collapse run {min(wrapped):.2f} s, ratio {min(wrapped) / min(bare):.3f}"
    )


if __name__ == "__main__":
    main()
