"""The miniature study on the real LIGGGHTS: local pool (interrupted, then resumed) and a real Slurm cluster
(a member killed by scancel, then resumed) give the same study.csv numbers; the invalid member is reported."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import NamedTuple

import pandas as pd
import pytest

from cfdem_collapse.errors import StudyError
from cfdem_collapse.scene import presets
from cfdem_collapse.scene.presets import Size
from cfdem_collapse.scene.scaling import Regime
from cfdem_collapse.study.fidelity import choose, fidelity_scene
from tests.conftest import interruptible
from tests.study.conftest import INVALID, MINI_BASE

pytestmark = pytest.mark.solver

COLLAPSE = str(Path(sys.executable).with_name("collapse"))
VALID = ["FM-r6-E2.5e6-s1", "FM-r6-E2.5e6-s2", "FM-r6-E5e6-s1", "FM-r6-E5e6-s2"]
JOBS = str(min(2, len(os.sched_getaffinity(0))))
#: Columns that must agree between two runs of the same members (same seeds, same rank count).
NUMBERS = ["grains", "phi", "dem_steps", "runout", "top", "t_arrest", "peak_Ekx_p", "t_peak_Ekx_p", "peak_Eky_p",
           "t_peak_Eky_p", "max_diff_runout", "max_diff_top"]  # fmt: skip


def collapse(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([COLLAPSE, *args], capture_output=True, text=True, env=env, timeout=900)


def manifest(study: Path, member: str) -> dict:
    path = study / "members" / member / "manifest.json"
    return json.loads(path.read_text()) if path.exists() else {}


def in_packing(study: Path, member: str) -> bool:
    """The member's run is in its first command, the packing (the runner records a command when it ends)."""
    data = manifest(study, member)
    return data.get("status") == "running" and not any("exit_status" in c for c in data.get("commands", []))


def wait_until(condition, timeout: float, what: str) -> None:
    deadline = time.time() + timeout
    while not condition():
        assert time.time() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


def finished(study: Path) -> set[str]:
    return {m for m in VALID if manifest(study, m).get("status") == "finished"}


class LocalStudy(NamedTuple):
    """The study folder, the manifests of the members finished before the interruption, the second run's output."""

    folder: Path
    before: dict
    output: str


@pytest.fixture(scope="module")
def local_study(mini_spec: Path, tmp_path_factory: pytest.TempPathFactory) -> LocalStudy:
    """The study run locally with --jobs 2 (on 2 cores), stopped by SIGINT while members pack, then run again.

    Returns the study folder, the manifests of the members that had finished before the interruption, and
    the second run's output.
    """
    study = tmp_path_factory.mktemp("local") / "mini"
    process = interruptible(
        [COLLAPSE, "study", "run", str(mini_spec), "--out", str(study), "--jobs", JOBS],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )

    def mid_run() -> bool:  # some finished, and one is packing (it starts over on resume; one in release resumes)
        return bool(finished(study)) and any(in_packing(study, m) for m in VALID)

    wait_until(mid_run, 300, "a finished member and a packing one")
    before = {m: manifest(study, m) for m in finished(study)}
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 130, stderr
    assert "resume with `collapse study run" in stderr
    states = {m: manifest(study, m).get("status") for m in VALID}
    assert "interrupted" in states.values(), states
    second = collapse("study", "run", str(mini_spec), "--out", str(study), "--jobs", JOBS)
    assert second.returncode == 1, second.stderr  # 1: the invalid member is listed as a problem
    return LocalStudy(study, before, second.stdout + second.stderr)


def test_interrupted_study_resumes_only_unfinished(local_study: LocalStudy) -> None:
    study, before, output = local_study.folder, local_study.before, local_study.output
    assert f"{len(VALID) - len(before)} to run" in output
    assert finished(study) == set(VALID)
    for member, data in before.items():  # finished members were not run again
        assert manifest(study, member) == data
    rerun = [m for m in VALID if m not in before]
    for member in rerun:  # the interrupted ones started over; their first attempt is archived, not deleted
        if (study / "members" / member / "archive").exists():
            archived = next((study / "members" / member / "archive").glob("*/manifest.json"))
            assert json.loads(archived.read_text())["status"] == "interrupted"
    assert any((study / "members" / m / "archive").exists() for m in rerun)


def test_invalid_member_is_reported_and_others_finish(local_study: LocalStudy) -> None:
    study, output = local_study.folder, local_study.output
    assert f"{INVALID}: invalid: column.h_i = 100.0" in output
    table = pd.read_csv(study / "study.csv").set_index("id")
    assert table.loc[INVALID, "state"] == "invalid"
    assert (table.loc[VALID, "state"] == "finished").all()
    assert not (study / "members" / INVALID).exists()


def test_metrics_are_physical(local_study: LocalStudy) -> None:
    study = local_study.folder
    table = pd.read_csv(study / "study.csv").set_index("id").loc[VALID]
    assert (table["runout"] > 0.3).all() and (table["top"] < 0).all()  # the column spread and fell
    assert ((table["peak_Ekx_p"] > 0) & (table["peak_Ekx_p"] < 1)).all()  # bounded by E_0
    assert (table["t_arrest"] > 1).all() and (table["t_arrest"] <= table["t_end"]).all()
    ref = table.loc[VALID[0]]
    assert ref["max_diff_runout"] == 0 and ref["reference"] == VALID[0]
    assert (table.loc[VALID[1:], "max_diff_runout"] > 0).all()  # other seeds pack differently
    assert (table["wall_packing"] > 0).all() and (table["wall_release"] > 0).all()
    assert ((table["phi"] > 0.45) & (table["phi"] < 0.64)).all()  # packed, below random close packing
    # the deposit is thinner further out: 0.2 h_i deep ends before 0.1 h_i deep, which ends before the tip
    assert (table["runout_h20"] <= table["runout_h10"]).all() and (table["runout_h10"] <= table["runout"] + 0.05).all()
    assert (table["runout_h20"] > 0).all()  # a column that spread: even its deep part lies beyond l_i
    parquet = pd.read_parquet(study / "study.parquet").set_index("id")
    pd.testing.assert_series_equal(parquet.loc[VALID, "runout"], table["runout"], check_names=False)


def test_accuracy_and_fidelity_choose_the_cheapest_member_within_the_tolerance(
    local_study: LocalStudy,
) -> None:
    study = local_study.folder
    analyzed = collapse("study", "analyze", str(study))
    assert analyzed.returncode == 0, analyzed.stderr
    assert "of FM-r6-E2.5e6-s1:" in analyzed.stdout or "no member is within 5%" in analyzed.stdout
    table = pd.read_csv(study / "study.csv").set_index("id").loc[VALID]
    ref = table.loc[VALID[0]]
    assert ref["error"] == 0 and ref["cost_fraction"] == 1 and ref["pareto"]  # nothing has a smaller error
    assert (table.loc[VALID[1:], "error"] > 0).all()
    cheapest = table["cost_fraction"].idxmin()
    assert table.loc[cheapest, "pareto"]  # nothing is cheaper
    assert choose(study, 0.0).member == VALID[0]  # only the reference itself is exact
    loose = choose(study, 10.0)
    assert loose.member == cheapest and loose.cost_fraction == pytest.approx(table.loc[cheapest, "cost_fraction"])
    with pytest.raises(StudyError, match="no member is within"):
        choose(study, -1.0)
    # the choice carries to another size as h_i / d_p and E relative to the preset's
    small = fidelity_scene(Regime.FREE_FALL, Size.S, loose)
    preset = presets.preset(Regime.FREE_FALL, Size.S, 6)
    assert small.column == preset.column and small.d_p == preset.d_p
    expected = {"FM-r6-E2.5e6": 2.5e6, "FM-r6-E5e6-": 5e6}
    e_m = next(v for k, v in expected.items() if loose.member.startswith(k))
    assert small.particles.youngs_modulus == pytest.approx(preset.particles.youngs_modulus * e_m / 2.5e8)
    assert (study / "figures" / "accuracy_cost.png").stat().st_size > 10_000


def test_slurm_gives_the_local_numbers(
    local_study: LocalStudy, mini_spec: Path, slurm: dict[str, str], tmp_path: Path
) -> None:
    study = tmp_path / "mini"
    submitted = collapse("study", "run", str(mini_spec), "--out", str(study), "--executor", "slurm", "--no-wait",
                         env=slurm)  # fmt: skip
    assert submitted.returncode == 1, submitted.stderr  # the invalid member
    assert "submitted Slurm job" in submitted.stderr
    victim = VALID[-1]
    wait_until(lambda: in_packing(study, victim), 300, f"{victim} packing on Slurm")
    job = json.loads((study / "logs" / f"{victim}.claim").read_text())["job"]
    subprocess.run(["scancel", job], check=True, env=slurm)

    def drained() -> bool:
        return (
            "slurm:" not in collapse("study", "status", str(study), env=slurm).stdout
            and not subprocess.run(["squeue", "-h"], capture_output=True, text=True, env=slurm).stdout.strip()
        )

    wait_until(drained, 300, "the Slurm queue to drain")
    status = collapse("study", "status", str(study), env=slurm).stdout
    assert victim in status and "interrupted" in status and "accounting is off" in status
    resumed = collapse("study", "run", str(mini_spec), "--out", str(study), "--executor", "slurm", env=slurm)
    assert "1 to run (slurm)" in resumed.stderr, resumed.stderr
    ours = pd.read_csv(study / "study.csv").set_index("id").loc[VALID, NUMBERS]
    local = pd.read_csv(local_study.folder / "study.csv").set_index("id").loc[VALID, NUMBERS]
    pd.testing.assert_frame_equal(ours, local)


#: One tiny member that needs a few minutes of release (about 2 CPU-min on a 2-core AMD EPYC, where 5 s of release
#: took 38 CPU-s and slurmctld let it finish at 60 s): Slurm's time limit (1 min) stops it part-way.
LONG_SPEC = """\
name = "time-limit"
description = "one member longer than its Slurm time limit"
reference = "FM-r6-s1"

[base]
regime = "free-fall"
size = "M"
resolution = 6

[set]
numerics.end_time = 15.0
numerics.n_frames = 50
particles.youngs_modulus = 2.5e6

[[members]]
numerics.seed = 1
"""


def test_a_member_stopped_by_slurms_time_limit_resumes_from_its_last_restart(
    slurm: dict[str, str], tmp_path: Path
) -> None:
    """sbatch --time 1: slurmctld stops the member a minute in (SIGTERM, then SIGKILL); the next `study run`
    continues it from the last whole restart (not from the start) to the end, with every frame."""
    spec, study = tmp_path / "long.toml", tmp_path / "long"
    spec.write_text(LONG_SPEC)
    member = "FM-r6-s1"
    first = collapse("study", "run", str(spec), "--out", str(study), "--executor", "slurm", "--time", "1", env=slurm)
    assert manifest(study, member).get("status") in ("running", "interrupted"), first.stderr
    status = collapse("study", "status", str(study), env=slurm).stdout
    assert member in status and "interrupted" in status
    releases = [c for c in manifest(study, member)["commands"] if c["name"] == "release"]
    assert len(releases) == 1  # stopped in its release, after a restart
    again = collapse("study", "run", str(spec), "--out", str(study), "--executor", "slurm", env=slurm)
    assert "1 to run (slurm)" in again.stderr, again.stderr
    data = manifest(study, member)
    assert data["status"] == "finished"
    resumed = [c for c in data["commands"] if c["name"] == "release"][-1]
    first_row = re.search(r"^\s+Step.*\n\s+(\d+)\s", Path(resumed["log"]).read_text(), re.M)
    assert first_row is not None and int(first_row.group(1)) > 0  # from a restart, not from the packing
    series = pd.read_csv(study / "members" / member / "post/series.csv")
    assert len(series) == 51


#: The mini study's E = 2.5e6 members under other ids (E set, not varied), and a seed it has not run.
REUSE_SPEC = (
    """\
name = "mini-reuse"
description = "two members that the mini study ran already, one it did not"
reference = "FM-r6-s1"

"""
    + MINI_BASE
    + """particles.youngs_modulus = 2.5e6

[[members]]
numerics.seed = 1

[[members]]
numerics.seed = 2
"""
)
SAME_RUNS = {"FM-r6-s1": "FM-r6-E2.5e6-s1", "FM-r6-s2": "FM-r6-E2.5e6-s2"}


def test_a_study_copies_the_runs_another_study_made(local_study: LocalStudy, tmp_path: Path) -> None:
    source = local_study.folder
    spec = tmp_path / "reuse.toml"
    spec.write_text(REUSE_SPEC + "\n[[members]]\nnumerics.seed = 4\n")
    dry = collapse("study", "run", str(spec), "--out", str(tmp_path / "dry"), "--reuse", str(source), "--dry-run")
    assert dry.returncode == 0, dry.stderr
    for ours, theirs in SAME_RUNS.items():
        assert f"{ours}: copy the finished run {source / 'members' / theirs}" in dry.stderr
    assert "FM-r6-s4: " in dry.stderr and " run " in dry.stderr.split("FM-r6-s4: ")[1]  # a new seed runs
    assert not (tmp_path / "dry").exists()

    spec.write_text(REUSE_SPEC)
    study = tmp_path / "reuse"
    reused = collapse("study", "run", str(spec), "--out", str(study), "--reuse", str(source))
    assert reused.returncode == 0, reused.stderr
    assert "0 to run" in reused.stderr
    ours = pd.read_csv(study / "study.csv").set_index("id")
    theirs = pd.read_csv(source / "study.csv").set_index("id").loc[list(SAME_RUNS.values())]
    theirs = theirs.rename(index={origin: member for member, origin in SAME_RUNS.items()})
    assert (ours["state"] == "finished").all()
    numbers = [c for c in NUMBERS if not c.startswith("max_diff")] + ["cpu_time"]
    pd.testing.assert_frame_equal(ours[numbers], theirs[numbers], check_dtype=False)  # theirs has a NaN row
    for member, origin in SAME_RUNS.items():  # a full copy that says where it came from
        assert ours.loc[member, "reused_from"] == str((source / "members" / origin).resolve())
        assert not (study / "members" / member / "post" / "series.csv").samefile(
            source / "members" / origin / "post" / "series.csv"
        )

    again = collapse("study", "run", str(spec), "--out", str(study))  # the copies are this study's members now
    assert again.returncode == 0 and "0 to run" in again.stderr, again.stderr

    wrong = collapse("study", "run", str(spec), "--out", str(study), "--reuse", str(tmp_path))
    assert wrong.returncode != 0 and f"--reuse {tmp_path}: not a study folder" in wrong.stdout + wrong.stderr


def test_a_study_waits_for_the_same_run_another_study_is_making(tmp_path: Path) -> None:
    """--reuse of a study that is running the member's scene right now: the member waits, then is copied."""
    specs = {}
    for name in ("making", "waiting"):
        specs[name] = tmp_path / f"{name}.toml"
        specs[name].write_text(
            f'name = "mini-{name}"\ndescription = "one tiny member"\n\n'
            + MINI_BASE
            + "particles.youngs_modulus = 2.5e6\n\n[[members]]\nnumerics.seed = 7\n"
        )
    making, waiting, member = tmp_path / "making", tmp_path / "waiting", "FM-r6-s7"
    first = subprocess.Popen(
        [COLLAPSE, "study", "run", str(specs["making"]), "--out", str(making), "--jobs", "1"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    wait_until(lambda: manifest(making, member).get("status") == "running", 300, "the first study's run")
    second = collapse("study", "run", str(specs["waiting"]), "--out", str(waiting), "--reuse", str(making))
    _, stderr = first.communicate(timeout=300)
    assert first.returncode == 0, stderr
    assert second.returncode == 0, second.stderr
    assert f"{member}: waiting for the same run in {making / 'members' / member}" in second.stderr
    assert "copied the run" in second.stderr
    assert manifest(waiting, member)["reused_from"] == str((making / "members" / member).resolve())
    assert not (waiting / "logs" / f"{member}.claim").exists()


def test_stiffness_compares_each_member_with_the_stiff_one_of_its_seed(local_study: LocalStudy) -> None:
    from cfdem_collapse.study import stiffness
    from cfdem_collapse.study.execute import open_study, states

    study = local_study.folder
    current = states(open_study(study))
    rows = stiffness.table(study, current, pd.read_csv(study / "study.csv")).set_index("id")
    pairs = {"FM-r6-E2.5e6-s1": "FM-r6-E5e6-s1", "FM-r6-E2.5e6-s2": "FM-r6-E5e6-s2"}  # same seed, E halved
    assert set(rows.index) == set(pairs) | set(pairs.values())
    for soft, stiff in pairs.items():
        assert rows.loc[soft, "stiff"] == stiff and rows.loc[soft, "E_over_stiff"] == pytest.approx(0.5)
        assert rows.loc[stiff, "runout_diff"] == 0 and rows.loc[stiff, "max_diff_runout"] == 0
        assert rows.loc[soft, "max_diff_runout"] > 0  # a softer grain packs and flows a little differently
        assert rows.loc[soft, "max_diff_runout"] >= abs(rows.loc[soft, "runout_diff"])  # the final one is included
        # a softer grain takes a longer step (dt ~ E^-1/2 at the rendered Hertz fraction): fewer DEM steps; their
        # CPU time is in the table (a tiny run's is mostly start-up, so its ratio is not asserted: a timing)
        table = pd.read_csv(study / "study.csv").set_index("id")
        assert table.loc[soft, "dem_steps"] / table.loc[stiff, "dem_steps"] == pytest.approx(0.5**0.5, rel=0.05)
        assert 0 < rows.loc[soft, "cpu_over_stiff"] < 10
    figure = stiffness.draw(study, current, study / "stiff.png")
    assert figure.stat().st_size > 10_000


def test_a_study_killed_outright_waits_for_the_run_it_left(tmp_path: Path) -> None:
    """SIGKILL of a study process leaves its member's `collapse run` going: the member is orphaned (not
    interrupted), and the next `study run` waits for that run and analyses it instead of starting it again."""
    spec = tmp_path / "orphan.toml"
    spec.write_text(
        'name = "mini-orphan"\ndescription = "one tiny member"\n\n'
        + MINI_BASE
        + "particles.youngs_modulus = 2.5e6\n\n[[members]]\nnumerics.seed = 8\n"
    )
    study, member = tmp_path / "orphan", "FM-r6-s8"
    first = subprocess.Popen(
        [COLLAPSE, "study", "run", str(spec), "--out", str(study), "--jobs", "1"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    wait_until(lambda: manifest(study, member).get("status") == "running", 300, "the member's run")
    first.kill()  # the study process only: its member runs in a session of its own
    first.wait(timeout=30)
    status = collapse("study", "status", str(study))
    assert "orphaned" in status.stdout + status.stderr, status.stdout
    again = collapse("study", "run", str(spec), "--out", str(study))
    assert again.returncode == 0, again.stdout + again.stderr
    assert f"{member}: waiting for its run, which outlived its study process" in again.stderr
    assert manifest(study, member)["status"] == "finished"
    assert (study / "members" / member / "post" / "series.csv").exists()
    assert not (study / "members" / member / "archive").exists()  # the run was not started over
    assert pd.read_csv(study / "study.csv").set_index("id").loc[member, "state"] == "finished"
