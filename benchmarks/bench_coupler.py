"""Cost of the built-in CFD-DEM coupler: against DEM alone, and against the number of grains.

For each resolution h_i / d_p of the IM preset, one packing is built, then the
same grains are released twice for the same number of DEM steps:
  - coupled: `collapse run --engine builtin` (fluid + coupling + hosted LIGGGHTS);
  - DEM only: the same scene without its fluid, `collapse run` (Debian's liggghts binary).
Loop times are read from the logs (the coupler's own 'wall' clock; LIGGGHTS'
'Loop time'), so start-up costs are excluded from both. Reports the ratio
coupled / DEM (target <= 2) and the exponent b of coupled cost ~ N_grains^b
(target <= 1.1).

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_coupler.py [cfd_steps] [resolutions...]
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from cfdem_collapse.case.cfd import cfd_plan
from cfdem_collapse.case.render import render_case
from cfdem_collapse.scene import presets

COLLAPSE = str(Path(sys.executable).with_name("collapse"))


def collapse_run(case: Path, *extra: str) -> None:
    result = subprocess.run([COLLAPSE, "run", str(case), *extra], capture_output=True, text=True)
    if result.returncode != 0:
        raise SystemExit(result.stderr)


def measure(resolution: int, cfd_steps: int, root: Path) -> dict[str, float]:
    scene = presets.preset("inertial", "M", resolution)
    ctx = cfd_plan(scene)
    scene = scene.replace(numerics={"end_time": cfd_steps * ctx.dt, "n_frames": 2})
    coupled, dry = root / f"IM-r{resolution}", root / f"IM-r{resolution}-dry"
    render_case(scene, coupled)
    render_case(scene.replace(name=f"{scene.name}-dry", fluid=None), dry)
    packing = subprocess.run(
        ["liggghts", "-in", "in.liggghts_init"], cwd=coupled / "DEM", check=True, capture_output=True, text=True
    ).stdout
    (dry / "DEM/post").mkdir(parents=True)
    shutil.copy(coupled / "DEM/post/packing.restart", dry / "DEM/post/packing.restart")
    collapse_run(coupled, "--engine", "builtin")
    collapse_run(dry)
    coupled_s = float(re.findall(r"wall (\S+) s", (coupled / "logs/coupler.log").read_text())[-1])
    dem_s = float(re.findall(r"Loop time of (\S+)", (dry / "logs/release.log").read_text())[-1])
    grains = int(re.search(r"TRIMMED n_column=(\d+)", packing).group(1))
    return {
        "resolution": resolution,
        "grains": grains,
        "cells": ctx.n_cells,
        "coupled_s": coupled_s,
        "dem_s": dem_s,
        "ratio": coupled_s / dem_s,
    }


def main() -> None:
    cfd_steps = int(sys.argv[1]) if len(sys.argv) > 1 else 2000
    resolutions = [int(a) for a in sys.argv[2:]] or [6, 10, 14]
    with tempfile.TemporaryDirectory() as tmp:
        rows = [measure(n, cfd_steps, Path(tmp)) for n in resolutions]
    print(f"{cfd_steps} CFD steps = {10 * cfd_steps} DEM steps per run")
    print(f"{'h_i/d_p':>8} {'grains':>7} {'cells':>6} {'coupled s':>10} {'DEM s':>8} {'ratio':>6}")
    for r in rows:
        print(
            f"{r['resolution']:8d} {r['grains']:7d} {r['cells']:6d} {r['coupled_s']:10.2f} {r['dem_s']:8.2f} "
            f"{r['ratio']:6.2f}"
        )
    grains = np.array([r["grains"] for r in rows], float)
    slope = np.polyfit(np.log(grains), np.log([r["coupled_s"] for r in rows]), 1)[0]
    print(f"coupled cost ~ N_grains^{slope:.2f}")


if __name__ == "__main__":
    main()
