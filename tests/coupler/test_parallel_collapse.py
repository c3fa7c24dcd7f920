"""A short immersed collapse on the built-in coupler, on 1 and on 2 MPI ranks (`collapse run --np`).

Same packing, same scene: the 2-rank run must keep every grain and follow the 1-rank run. Not
bitwise: on 2 ranks LIGGGHTS sums each grain's contact forces in another order (its neighbour
lists and ghosts follow the decomposition) and the cell sums of the exchange are added rank by
rank, so the two runs differ by round-off from the first step, which the contacts amplify; over one
inertial time t_I (250 CFD steps) they agree to ~1e-5 in kinetic energy and to the dump precision in x_f, y_t.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd
import pytest

from cfdem_collapse.case.cfd import cfd_plan
from cfdem_collapse.case.render import render_case
from cfdem_collapse.coupler.engine import OVERLAP_ENV, SPLIT_PREFIX, read_split
from cfdem_collapse.scene import presets
from cfdem_collapse.scene.definition import Scene

pytestmark = pytest.mark.solver

COLLAPSE = str(Path(sys.executable).with_name("collapse"))
CFD_STEPS = 250


def collapse(*args: str, env: dict[str, str] | None = None) -> None:
    result = subprocess.run(
        [COLLAPSE, *args], capture_output=True, text=True, timeout=900, env={**os.environ, **(env or {})}
    )
    assert result.returncode == 0, (result.stdout + result.stderr)[-3000:]


class Packing(NamedTuple):
    """A scene and the packing restart every run of the module starts from."""

    scene: Scene
    restart: Path


@pytest.fixture(scope="module")
def packed(tmp_path_factory: pytest.TempPathFactory) -> Packing:
    """The short soft IM scene and its packing restart (one pour for every run of the module)."""
    scene = presets.preset("inertial", "M", 6).replace(particles={"youngs_modulus": 2.5e6})  # soft: fewer steps
    scene = scene.replace(numerics={"end_time": CFD_STEPS * cfd_plan(scene).dt, "n_frames": 5})
    case = tmp_path_factory.mktemp("packing") / "case"
    render_case(scene, case)
    packing = subprocess.run(
        ["liggghts", "-in", "in.liggghts_init"], cwd=case / "DEM", capture_output=True, text=True, timeout=600
    )
    assert packing.returncode == 0, packing.stdout[-2000:]
    return Packing(scene, case / "DEM/post/packing.restart")


def released(packed: Packing, case: Path, n_ranks: int, env: dict[str, str] | None = None) -> Path:
    """`case` rendered from the packed scene, run on the built-in coupler with n_ranks and analysed."""
    scene, restart = packed.scene, packed.restart
    render_case(scene, case)
    (case / "DEM/post").mkdir(parents=True, exist_ok=True)
    shutil.copy(restart, case / "DEM/post/packing.restart")
    collapse("run", str(case), "--engine", "builtin", "--np", str(n_ranks), env=env)
    collapse("analyze", str(case))
    return case


def split_of(case: Path) -> dict[str, float]:
    """The coupler's closing split of a case: ms per coupling step of each part."""
    split = read_split((case / "logs/coupler.log").read_text())
    assert split is not None, f"{case}: no '{SPLIT_PREFIX}' line"
    return split


def outputs(case: Path) -> dict[str, bytes]:
    """Every LIGGGHTS dump and every written fluid field of a case, by its path in the case."""
    files = [*(case / "DEM/post/dumps").iterdir(), *(case / "CFD").glob("[0-9]*/*")]
    return {str(f.relative_to(case)): f.read_bytes() for f in sorted(files) if f.is_file()}


@pytest.fixture(scope="module")
def one_rank(packed: Packing, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return released(packed, tmp_path_factory.mktemp("np1") / "case", 1)


def test_collapse_on_two_ranks_keeps_every_grain_and_follows_one_rank(
    packed: Packing, one_rank: Path, tmp_path: Path
) -> None:
    scene = packed.scene
    cases = {1: one_rank, 2: released(packed, tmp_path / "np2", 2)}
    series = {n: pd.read_csv(case / "post/series.csv") for n, case in cases.items()}
    one, two = series[1], series[2]
    # rank 0 alone solves the fluid, by default after the exchange (the sequential order: on several ranks a
    # fluid thread beside rank 0's DEM holds every rank back), and broadcasts its fields on the loop's thread
    assert "overlap=off ranks=2 fluid=root" in (cases[2] / "logs/coupler.log").read_text()
    assert split_of(cases[1])["broadcast"] == 0 < split_of(cases[2])["broadcast"]
    # LIGGGHTS' screen (rank 0's) compacted at every write time: no run's "Loop time" left, a thermo row per write
    for case in cases.values():
        screen = (case / "logs/liggghts_coupled.screen").read_text()
        assert "Loop time of" not in screen and "CFD Coupling established" not in screen
        rows = [w for w in map(str.split, screen.splitlines()) if w and all(re.fullmatch(r"[-+.0-9eE]+", x) for x in w)]
        assert screen.count("    Step ") == 1 and len(rows) == len(one) - 1, screen[-2000:]
    # the fluid beside the DEM on 2 ranks as well (CFDEM_COLLAPSE_OVERLAP=on): the same bytes
    beside = released(packed, tmp_path / "np2-beside", 2, env={OVERLAP_ENV: "on"})
    assert "overlap=on ranks=2" in (beside / "logs/coupler.log").read_text()
    assert outputs(beside) == outputs(cases[2])
    assert len(one) == len(two) == 6
    assert two["n_p"].nunique() == 1 and two["n_p"].iloc[0] == one["n_p"].iloc[0]  # every grain kept
    # the column has started to move: the front advanced, the kinetic energy is well above round-off
    d_p = scene.d_p
    assert one["x_f"].iloc[-1] - one["x_f"].iloc[0] > 0.5 * d_p and one["Ekx_p"].iloc[-1] > 1e-3 * one["E0"].iloc[-1]
    assert np.abs(two["x_f"] - one["x_f"]).max() < 0.1 * d_p
    assert np.abs(two["y_t"] - one["y_t"]).max() < 0.1 * d_p
    energy_1, energy_2 = (s[["Ekx_p", "Eky_p"]].sum(axis=1) for s in (one, two))
    assert energy_2.to_numpy() == pytest.approx(energy_1.to_numpy(), rel=0.01, abs=1e-4 * one["E0"].iloc[-1])
    # the recorded CPU time is the ranks' (mpirun itself idles): wait4 counts the children mpirun reaped, so
    # two ranks sharing the one-rank run's work record at least about its CPU time
    cpu = {n: json.loads((case / "manifest.json").read_text())["commands"][-1]["cpu_time"] for n, case in cases.items()}
    assert cpu[2] > 0.5 * cpu[1] > 0


def test_fluid_beside_the_dem_gives_the_sequential_order_bit_for_bit(
    packed: Packing, one_rank: Path, tmp_path: Path
) -> None:
    """The default run (the fluid step on its own thread while LIGGGHTS runs) against
    CFDEM_COLLAPSE_OVERLAP=off (cfdemSolverPiso's order, one after the other): the same dumps and fluid
    fields byte for byte, and the logs say which order ran."""
    sequential = released(packed, tmp_path / "sequential", 1, env={OVERLAP_ENV: "off"})
    logs = {case: (case / "logs/coupler.log").read_text() for case in (one_rank, sequential)}
    assert "overlap=on" in logs[one_rank] and "overlap=off" in logs[sequential]
    overlapped, ordered = outputs(one_rank), outputs(sequential)
    assert len(ordered) > 5 and sum(name.startswith("CFD/") for name in ordered) >= 5  # dumps and fields
    assert overlapped.keys() == ordered.keys()
    assert [name for name in ordered if overlapped[name] != ordered[name]] == []


def test_builtin_np_launches_mpirun_and_refuses_more_ranks_than_z_cells(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from cfdem_collapse.cli import app

    case = tmp_path / "IM"
    scene = presets.preset("inertial", "M", 6)
    render_case(scene, case)
    nz = cfd_plan(scene).nz
    result = CliRunner().invoke(app, ["run", str(case), "--engine", "builtin", "--np", "2", "--dry-run"])
    assert result.exit_code == 0, result.output
    coupler = result.output.splitlines()[-1]
    assert "mpirun -np 2" in coupler and "-m mpi4py -m cfdem_collapse.coupler" in coupler
    assert "-in in.liggghts_init" in result.output and "mpirun -np 2 stdbuf" not in result.output  # packing: 1 rank
    result = CliRunner().invoke(app, ["run", str(case), "--engine", "builtin", "--np", str(nz + 1), "--dry-run"])
    assert result.exit_code != 0
    assert f"--np = {nz + 1}" in result.output and f"nz = {nz} cells" in result.output
