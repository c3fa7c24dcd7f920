"""What a fresh checkout's first coupled run pays for numba's compilation, with and without `make setup`'s
precompile step (`python -m cfdem_collapse.coupler.precompile`).

In an empty numba cache (NUMBA_CACHE_DIR in a temporary folder, so the checkout's own cache is left
alone): the precompile step's time (it compiles every kernel); a second call of it (it loads them);
then a short immersed run on the built-in coupler (IM at h_i = 6 d_p, 20 CFD steps, after its
packing) with that cache: the time its log gives for loading the kernels, and the cache files the
run added (none: every kernel it called was compiled by the precompile step). Then the same run
in a second empty cache without the precompile step: what the first run pays without it.

    .venv/bin/python benchmarks/bench_first_run.py
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from cfdem_collapse.case.cfd import cfd_plan
from cfdem_collapse.case.render import render_case
from cfdem_collapse.scene import presets

COLLAPSE = str(Path(sys.executable).with_name("collapse"))
CFD_STEPS = 20


def timed(argv: list[str], cache: Path, cwd: Path | None = None) -> tuple[float, str]:
    start = time.perf_counter()
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    result = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, check=True)
    return time.perf_counter() - start, result.stdout


def coupled_run(case: Path, cache: Path) -> tuple[float, float, int]:
    """(wall of `collapse run`, the kernels' time from its log, cache files it added)."""
    before = set(cache.rglob("*"))
    wall, _ = timed([COLLAPSE, "run", str(case), "--engine", "builtin", "--force"], cache)
    log = (case / "logs/coupler.log").read_text()
    kernels = float(re.search(r"numba kernels compiled or loaded in (\S+) s", log).group(1))
    return wall, kernels, len(set(cache.rglob("*")) - before)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        scene = presets.preset("inertial", "M", 6)
        scene = scene.replace(numerics={"end_time": CFD_STEPS * cfd_plan(scene).dt, "n_frames": 2})
        case = root / "IM"
        render_case(scene, case)
        subprocess.run(["liggghts", "-in", "in.liggghts_init"], cwd=case / "DEM", check=True, capture_output=True)
        precompile = [sys.executable, "-m", "cfdem_collapse.coupler.precompile"]
        cold, warm = root / "cache-precompiled", root / "cache-empty"
        first, _ = timed(precompile, cold)
        again, _ = timed(precompile, cold)
        print(f"precompile in an empty cache: {first:.1f} s; again: {again:.1f} s")
        wall, kernels, added = coupled_run(case, cold)
        print(f"first coupled run after it: {wall:.1f} s, kernels loaded in {kernels:.1f} s, {added} cache files added")
        wall, kernels, added = coupled_run(case, warm)
        print(f"first coupled run without it: {wall:.1f} s, kernels compiled in {kernels:.1f} s")


if __name__ == "__main__":
    main()
