"""Cost of the built-in CFD-DEM coupler: against DEM alone, per part, against N_grains, and on 2 MPI ranks.

For each resolution h_i / d_p of the IM preset, one packing is built, then the same grains are
released for the same number of DEM steps:
  - coupled: `collapse run --engine builtin` (fluid + exchange + hosted LIGGGHTS), one rank, in the
    sequential order (CFDEM_COLLAPSE_OVERLAP=off) and with the fluid beside the DEM (the default);
  - DEM only: the same scene without its fluid, `collapse run` (Debian's liggghts binary).
Loop times are read from the logs (the coupler's closing 'coupling split' line; LIGGGHTS' 'Loop
time'), so start-up costs are excluded from both. The coupler's line splits each coupling step into
DEM (LIGGGHTS' run of couplingInterval steps), exchange (voidfraction, drag, cell sums; 'reduce' is
its MPI part), fluid fields (u, grad p, div tau at the cells), broadcast (rank 0 sending them to the other ranks),
fluid (FluidSolver.step: momentum, pressure, correctors), output, and the Python overhead (the rest of the loop).

At the largest resolution (default h_i = 30 d_p, the paper's) the coupled run is repeated on 2 MPI
ranks (`--np 2`) with the fluid replicated on both ranks and on rank 0 alone, each in the default order (the
sequential one on several ranks), and on rank 0 beside the DEM (CFDEM_COLLAPSE_OVERLAP=on); and the DEM-only run
too, for the speed-up. Targets (issue 7): coupled / DEM <= 1.5 at one rank, cost ~ N_grains^b with
b <= 1.0, speed-up at np = 2 >= 1.7. The packings are shortened (the pour's settling stage cut to
SETTLE_STEPS; a full h_i = 30 packing is ~0.6 M steps of 11 k grains) and the fill trimmed at h_i as
usual, so the column is looser than a production packing; the grain count is the one released.

A short run's DEM script would write its THERMO_LINES thermo lines (each with the time-step check) and
RESTARTS restart files within the few steps it runs (a restart every 33 DEM steps at 100 CFD steps, ~4 ms
each for the coupled run's 11 k grains, whose restart carries the coupling fixes' per-atom arrays): both
cases' scripts get the thermo, check, dump and restart intervals of the full-length run instead
(`full_run_output`). The coupler's own writes at its write times (OpenFOAM fields and a checkpoint, two in a
short run, one per ~700 coupling steps in a full one) are its 'output' part, left out of the ratio to DEM
only.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_coupler.py [cfd_steps] [resolutions...] [--serial]

(--serial: no 2-rank runs, e.g. for a baseline of an older version put first on PYTHONPATH.)

Resolutions >= LARGE run min(cfd_steps, LARGE_STEPS) CFD steps. The machine's core count and
load average are printed: ratios measured on a machine shared with other work are noisy, and MPI
speed-ups need the cores to themselves; the 2-rank speed-up is therefore also given on CPU time
(one rank's loop CPU time over the larger of the two ranks'), what it would be on idle cores.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from cfdem_collapse.case.cfd import cfd_plan
from cfdem_collapse.case.render import dem_plan, render_case
from cfdem_collapse.coupler.engine import FLUID_PLACEMENT_ENV, OVERLAP_ENV, FluidPlacement, read_split
from cfdem_collapse.scene import presets
from cfdem_collapse.scene.definition import Scene

COLLAPSE = str(Path(sys.executable).with_name("collapse"))
SETTLE_STEPS = 60000  # the pour's settling stage, shortened (DEM steps)
RELAX_STEPS = 5000
LARGE, LARGE_STEPS = 30, 100  # resolutions >= LARGE run at most LARGE_STEPS CFD steps
#: The 2-rank runs: where the fluid is solved, and in which order ("auto": the default, sequential on several ranks)
TWO_RANKS = (
    (FluidPlacement.REPLICATED, "auto"),
    (FluidPlacement.ROOT, "auto"),
    (FluidPlacement.ROOT, "on"),
)
PARTS = ("dem", "exchange", "reduce", "fluid_fields", "broadcast", "fluid", "wait", "output", "overhead")
#: Not a part of the wall time: the loop's CPU time (the largest over the ranks).
CPU = "cpu"


def collapse_run(case: Path, *extra: str, env: dict[str, str] | None = None) -> None:
    result = subprocess.run(
        [COLLAPSE, "run", str(case), "--force", *extra],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
    )
    if result.returncode != 0:
        raise SystemExit(result.stderr)


def split_of(case: Path, cfd_steps: int) -> dict[str, float]:
    """ms per coupling step of each part, from the coupler's closing line (a coupler without it: the
    total from its last 'wall' clock, for a baseline of an older version on PYTHONPATH)."""
    log = (case / "logs/coupler.log").read_text()
    split = read_split(log)
    if split is None:
        return {"total": 1e3 * float(re.findall(r"wall (\S+) s", log)[-1]) / cfd_steps}
    parts = {k: v for k, v in split.items() if k in (*PARTS, CPU, "total")}
    parts.setdefault("total", sum(v for k, v in parts.items() if k not in ("reduce", CPU)))  # an older coupler
    return parts


def dem_ms(case: Path, cfd_steps: int) -> float:
    """DEM-only loop time per coupling interval (ms), from LIGGGHTS' 'Loop time'."""
    loop = float(re.findall(r"Loop time of (\S+)", (case / "logs/release.log").read_text())[-1])
    return 1e3 * loop / cfd_steps


def full_run_output(short: Path, full: Scene) -> None:
    """The DEM script of case `short` with the output intervals of the scene `full` (the same at full length): its
    thermo line and the time-step check printed in it (`render.THERMO_LINES` per run), its frame dumps and its
    restart files (`render.RESTARTS`)."""
    plan = dem_plan(full)
    script = short / "DEM/in.liggghts_run"
    text = script.read_text()
    for pattern, interval in (
        (r"^(thermo\s+)\d+", plan.thermo_interval),
        (r"(check/timestep/gran\s+)\d+", plan.thermo_interval),
        (r"^(dump\s+frames\s+all\s+custom\s+)\d+", plan.output_interval),
        (r"^(restart\s+)\d+", plan.restart_interval),
    ):
        text, n = re.subn(pattern, rf"\g<1>{interval}", text, flags=re.M)
        if n != 1:
            raise SystemExit(f"{script}: {n} matches of {pattern!r}")
    script.write_text(text)


def cases(resolution: int, cfd_steps: int, root: Path) -> tuple[Path, Path, int, int]:
    """Coupled and dry case folders sharing one (shortened) packing, with a full run's DEM output intervals;
    grains and cells."""
    full = presets.preset("inertial", "M", resolution)
    ctx = cfd_plan(full)
    scene = full.replace(numerics={"end_time": cfd_steps * ctx.dt, "n_frames": 2})
    coupled, dry = root / f"IM-r{resolution}", root / f"IM-r{resolution}-dry"
    render_case(scene, coupled)
    render_case(scene.replace(name=f"{scene.name}-dry", fluid=None), dry)
    full_run_output(coupled, full)
    full_run_output(dry, full.replace(fluid=None))
    shortened = ["-var", "n_settle", str(SETTLE_STEPS), "-var", "n_relax", str(RELAX_STEPS)]
    packing = subprocess.run(
        ["liggghts", "-in", "in.liggghts_init", *shortened],
        cwd=coupled / "DEM",
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    (dry / "DEM/post").mkdir(parents=True)
    shutil.copy(coupled / "DEM/post/packing.restart", dry / "DEM/post/packing.restart")
    grains = int(re.search(r"TRIMMED n_column=(\d+)", packing).group(1))
    return coupled, dry, grains, ctx.n_cells


def measure(resolution: int, cfd_steps: int, root: Path, parallel: bool) -> dict:
    coupled, dry, grains, cells = cases(resolution, cfd_steps, root)
    row: dict = {"resolution": resolution, "grains": grains, "cells": cells, "steps": cfd_steps}
    collapse_run(coupled, "--engine", "builtin", env={OVERLAP_ENV: "off"})
    row["sequential"] = split_of(coupled, cfd_steps)
    collapse_run(coupled, "--engine", "builtin")
    collapse_run(dry)
    row["split"], row["dem_only"] = split_of(coupled, cfd_steps), dem_ms(dry, cfd_steps)
    if parallel:
        for placement, order in TWO_RANKS:
            env = {FLUID_PLACEMENT_ENV: placement, OVERLAP_ENV: order}
            collapse_run(coupled, "--engine", "builtin", "--np", "2", env=env)
            row[f"np2_{placement}_{order}"] = split_of(coupled, cfd_steps)
        collapse_run(dry, "--np", "2")
        row["dem_only_np2"] = dem_ms(dry, cfd_steps)
    return row


def main() -> None:
    args = [a for a in sys.argv[1:] if a != "--serial"]
    parallel = "--serial" not in sys.argv
    cfd_steps = int(args[0]) if args else 300
    resolutions = sorted(int(a) for a in args[1:]) or [6, 10, 14, 30]
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        rows = [
            measure(
                n, cfd_steps if n < LARGE else min(cfd_steps, LARGE_STEPS), Path(tmp), parallel and n == resolutions[-1]
            )
            for n in resolutions
        ]
    print(f"{os.cpu_count()} cores; load average {load_before[0]:.1f} before, {os.getloadavg()[0]:.1f} after")
    print(f"{cfd_steps} CFD steps per run (h_i >= {LARGE} d_p: {min(cfd_steps, LARGE_STEPS)}), 10 DEM steps each")
    print(
        "one rank, ms per coupling step (sequential: the fluid step, then the DEM; overlap: side by side); "
        "ratio = (coupled - output) / DEM-only:"
    )
    head = " ".join(f"{p:>9}" for p in PARTS)
    columns = f"{'h_i/d_p':>7} {'grains':>6} {'cells':>6} {'DEM-only':>9} {'order':>10} {'coupled':>9} {'ratio':>6}"
    print(f"{columns} | {head}")
    for r in rows:
        for order, s in (("sequential", r["sequential"]), ("overlap", r["split"])):
            parts = " ".join(f"{s.get(p, 0.0):9.3f}" for p in PARTS)
            ratio = (s["total"] - s.get("output", 0.0)) / r["dem_only"]
            print(
                f"{r['resolution']:7d} {r['grains']:6d} {r['cells']:6d} {r['dem_only']:9.3f} {order:>10} "
                f"{s['total']:9.3f} {ratio:6.2f} | {parts}"
            )
        print(f"{'':7} overlap / sequential: wall {r['split']['total'] / r['sequential']['total']:.2f}x")
    if len(rows) > 1:  # the exponent needs two resolutions at least
        grains = np.array([r["grains"] for r in rows], float)
        slope = np.polyfit(np.log(grains), np.log([r["split"]["total"] for r in rows]), 1)[0]
        print(f"coupled cost ~ N_grains^{slope:.2f} (h_i = {resolutions[0]}..{resolutions[-1]} d_p)")
    big = rows[-1]
    if not parallel:
        return
    print(
        f"h_i = {big['resolution']} d_p on 2 MPI ranks, ms per coupling step (speed-up against one rank in "
        "the sequential order; on CPU time against one rank with the overlap):"
    )
    for placement, order in TWO_RANKS:
        s = big[f"np2_{placement}_{order}"]
        parts = " ".join(f"{p}={s.get(p, 0.0):.3f}" for p in PARTS)
        print(
            f"  coupled, fluid {placement:10s} {order:5s}: {s['total']:9.3f} "
            f"({big['sequential']['total'] / s['total']:.2f}x; on CPU time {big['split'][CPU] / s[CPU]:.2f}x) | {parts}"
        )
    print(f"  DEM only                 : {big['dem_only_np2']:9.3f} ({big['dem_only'] / big['dem_only_np2']:.2f}x)")


if __name__ == "__main__":
    main()
