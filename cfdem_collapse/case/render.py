"""Render a scene into a self-describing case folder with the Jinja2 templates.

Layout (../shared/design.md): scene.toml, DEM/in.liggghts_init,
DEM/in.liggghts_run, CFD/ (only where the scene needs the fluid), and after a
run DEM/post/, logs/, manifest.json. Rendering is deterministic for a scene
(seeds derive from numerics.seed), and never overwrites a file with different
content.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from cfdem_collapse.case.cfd import cfd_context, render_cfd
from cfdem_collapse.case.templates import render, write_files
from cfdem_collapse.scene.definition import POUR_HEIGHT_FACTOR, Scene
from cfdem_collapse.scene.physics import PhysicsPlan, select_physics
from cfdem_collapse.scene.scaling import t_free_fall

#: Where the release run writes its text dumps, relative to the case.
DUMP_DIR = Path("DEM/post/dumps")
#: Solid fraction expected after settling (J19 section 3.1 reports ~0.56) and
#: the excess poured so that the settled column overtops h_i before trimming.
EXPECTED_PACKING = 0.58
POUR_EXCESS = 1.12
#: Settling stage length in free-fall times of the pour height: 4 leaves a
#: kinetic energy of ~1e-13 J at h_i = 10 d_p (measured with LIGGGHTS 3.8).
SETTLE_FALL_TIMES = 4.0
#: Rest after trimming, as a fraction of the settling stage.
RELAX_FRACTION = 0.25
#: Thermo lines (progress) per run and restart files per run.
THERMO_LINES = 200
RESTARTS = 10


def _primes_above(start: int, count: int) -> list[int]:
    """`count` primes above `start` (LIGGGHTS wants distinct prime seeds > 10000)."""
    out, n = [], start
    while len(out) < count:
        n += 1
        if n % 2 and all(n % k for k in range(3, math.isqrt(n) + 1, 2)):
            out.append(n)
    return out


def dem_context(scene: Scene) -> dict[str, Any]:
    """Template variables of the DEM scripts (SI units)."""
    p = scene.particles
    length, height, width = scene.size
    classes = scene.diameter_classes
    mean_volume = sum(f * math.pi * d**3 / 6.0 for d, f in classes)
    d_b = p.d_b * p.d_p
    n_insert = math.ceil(POUR_EXCESS * EXPECTED_PACKING * scene.l_i * scene.h_i * width / mean_volume)
    fill_height = d_b + POUR_HEIGHT_FACTOR * scene.h_i
    settle_time = SETTLE_FALL_TIMES * t_free_fall(fill_height, p.rho_p, 0.0)
    n_steps = scene.n_steps
    context = {
        "seeds": _primes_above(10000 + 97 * scene.numerics.seed % 900000, len(classes) + 2),
        "d_p": p.d_p,
        "rho_p": p.rho_p,
        "youngs_modulus": p.youngs_modulus,
        "poisson_ratio": p.poisson_ratio,
        "restitution": p.restitution,
        "friction": p.friction,
        "friction_pour": p.friction,
        "d_b": d_b,
        "l_i": scene.l_i,
        "h_i": scene.h_i,
        "trim_height": d_b + scene.h_i,
        "L": length,
        "H": height,
        "W": width,
        "templates": [{"diameter": d, "fraction": f} for d, f in classes],
        "n_insert": n_insert,
        "fill_height": fill_height,
        "dt": scene.dt,
        "n_settle_steps": math.ceil(settle_time / scene.dt),
        "n_relax_steps": math.ceil(RELAX_FRACTION * settle_time / scene.dt),
        "n_steps": n_steps,
        "output_interval": scene.output_every,
        "thermo_interval": max(1, n_steps // THERMO_LINES),
        "restart_interval": max(1, n_steps // RESTARTS),
        "dump_pattern": str(DUMP_DIR.relative_to("DEM") / "dump.*.liggghts"),
        "processors": "1 1 *",  # split the periodic width: the column then spreads over all ranks
        "coupled": False,
    }
    if select_physics(scene).fluid:
        cfd = cfd_context(scene)
        context.update(
            coupled=True,
            coupling_interval=cfd["coupling_interval"],
            dem_force_fix=cfd["dem_force_fix"],
            processors=cfd["processors"],
            output_interval=cfd["write_every_dem_steps"],
        )
    return context


def render_case(scene: Scene, case: Path) -> PhysicsPlan:
    """Render `scene` into the folder `case`; returns the physics the scene gets."""
    existing = case / "scene.toml"
    if existing.exists() and existing.read_text() != scene.to_toml():
        raise FileExistsError(f"{case} holds a different scene ({existing}); choose another --out")
    plan = select_physics(scene)
    context = dem_context(scene)
    files = {case / "scene.toml": scene.to_toml()}
    for name in ("in.liggghts_init", "in.liggghts_run"):
        files[case / "DEM" / name] = render(f"DEM/{name}.j2", context)
    write_files(files)
    render_cfd(scene, case)
    return plan
