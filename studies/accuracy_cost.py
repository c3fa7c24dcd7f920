"""What accuracy costs in time: one preset at several resolutions h_i / d_p.

Every resolution keeps the dimensionless groups of the preset (St, r_rho,
Re, aspect ratio, E/(rho_p g d_p)); only the number of grains changes. For each
resolution the study renders, runs and analyses the case, then tabulates the
final runout (x_f - l_i)/l_i, the final top height (y_t - h_i)/h_i, the grain
count and the wall time (packing and release), and fits wall time ~ N_p^b.

    .venv/bin/python studies/accuracy_cost.py [--regime free-fall] [--size M] [--resolutions 6 8 10 14]

Results: studies/out/accuracy_cost_<ID>.csv and .png (J19's resolution is 30).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from cfdem_collapse.analysis.report import analyze_case  # noqa: E402
from cfdem_collapse.case.render import render_case  # noqa: E402
from cfdem_collapse.run.runner import run_case  # noqa: E402
from cfdem_collapse.scene import presets  # noqa: E402

OUT = Path(__file__).resolve().parent / "out"


def run_resolution(regime: str, size: str, resolution: int) -> dict[str, float]:
    scene = presets.preset(regime, size, resolution)
    case = OUT / "cases" / f"{scene.name}-r{resolution}"
    render_case(scene, case)
    manifest = json.loads((case / "manifest.json").read_text()) if (case / "manifest.json").exists() else {}
    if manifest.get("status") != "finished":
        manifest = run_case(case, resume=manifest.get("status") == "interrupted").data
    series_path, _ = analyze_case(case)
    series = pd.read_csv(series_path)
    wall = {c["name"]: c["wall_time"] for c in manifest["commands"]}
    return {
        "resolution": resolution,
        "n_grains": int(series["n_p"].iloc[0]),
        "n_steps": scene.n_steps,
        "runout": (series["x_f"].iloc[-1] - scene.l_i) / scene.l_i,
        "top": (series["y_t"].iloc[-1] - scene.h_i) / scene.h_i,
        "packing_s": wall.get("packing", np.nan),
        "release_s": wall["release"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--regime", default="free-fall")
    parser.add_argument("--size", default="M")
    parser.add_argument("--resolutions", type=int, nargs="+", default=[6, 8, 10, 14])
    args = parser.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    table = pd.DataFrame([run_resolution(args.regime, args.size, n) for n in args.resolutions])
    slope = np.polyfit(np.log(table["n_grains"]), np.log(table["release_s"]), 1)[0]
    name = presets.preset(args.regime, args.size, args.resolutions[0]).name
    table.to_csv(OUT / f"accuracy_cost_{name}.csv", index=False)
    print(table.to_string(index=False))
    print(f"release wall time ~ N_grains^{slope:.2f}")

    fig, (a, b) = plt.subplots(1, 2, figsize=(8, 3.2), constrained_layout=True)
    a.plot(table["resolution"], table["runout"], "ko-", label="$(x_f - l_i)/l_i$")
    a.plot(table["resolution"], table["top"], "s--", color="0.5", label="$(y_t - h_i)/h_i$")
    a.set_xlabel("$h_i/d_p$")
    a.legend(frameon=False)
    b.loglog(table["n_grains"], table["release_s"], "ko-")
    b.set_xlabel("grains")
    b.set_ylabel("release wall time (s)")
    b.set_title(f"slope {slope:.2f}", fontsize=9)
    fig.suptitle(f"{name}: final deposit vs resolution, and its cost", fontsize=10)
    fig.savefig(OUT / f"accuracy_cost_{name}.png", dpi=130)


if __name__ == "__main__":
    main()
