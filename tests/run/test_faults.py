"""Crash consistency on the real LIGGGHTS: what a killed run leaves is read up to its last complete frame and
resumed from its last complete restart.

A run is killed with SIGKILL on its whole process group (`collapse run` and LIGGGHTS: what a cluster's time
limit, an OOM kill or a lost node does) at random moments, many times over, and the cuts a kill can make
while LIGGGHTS writes (a dump, a restart) are also made on purpose, on real output, so that each one is
tested whatever the random kills happen to hit.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pandas as pd
import pytest

from cfdem_collapse.case.paths import ARCHIVE, DUMP_DIR, RESTART_DIR, CasePaths, output_step
from cfdem_collapse.errors import DumpFormatError
from cfdem_collapse.output.dumps import dump_files, read_file, read_frames
from cfdem_collapse.run.engines import latest_restart
from cfdem_collapse.scene.definition import Scene
from tests.conftest import COLLAPSE, collapse
from tests.run.test_runner import copy_case, packed, tiny_scene  # noqa: F401 (packed: the fixture)

pytestmark = pytest.mark.solver


def long_scene(end_time: float = 0.3) -> Scene:
    """The tiny scene run longer (0.3 s: 5x, ~10 s of release on one core): time for kills at random moments."""
    return tiny_scene().replace(numerics={"end_time": end_time, "n_frames": round(100 * end_time)})


def long_case(packed: Path, case: Path, end_time: float = 0.3) -> Path:  # noqa: F811
    """A long_scene case with the tiny case's packing (only the release's length differs)."""
    return copy_case(packed, case, long_scene(end_time))


def final_steps(scene: Scene | None = None) -> list[int]:
    """The frame steps of a finished release run of the scene (default: the tiny scene)."""
    scene = scene or tiny_scene()
    return list(range(0, scene.n_steps - scene.n_steps % scene.output_every + 1, scene.output_every))


def complete_frames(case: Path) -> list[int]:
    """Steps of the dump files that read as whole frames."""
    return whole_frames(case / DUMP_DIR)


def archived_frames(case: Path) -> set[int]:
    """Steps of the whole frames that resumed runs moved to archive/ before writing them again."""
    return {step for folder in (case / ARCHIVE).glob(f"*/{DUMP_DIR}") for step in whole_frames(folder)}


def whole_frames(folder: Path) -> list[int]:
    steps: list[int] = []
    for path in dump_files(folder) if folder.is_dir() else []:
        try:
            steps += [frame.step for frame in read_file(path)]
        except DumpFormatError:
            pass
    return steps


def kill(process: subprocess.Popen) -> None:
    """SIGKILL to `collapse run` and its solvers (each in a session of its own), as a time limit or a lost node
    stops them all at once."""
    children = Path(f"/proc/{process.pid}/task/{process.pid}/children").read_text().split()
    for pid in [process.pid, *map(int, children)]:
        try:
            os.killpg(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    process.wait(timeout=60)


def cut(path: Path, fraction: float) -> None:
    """Keep the first `fraction` of a file's bytes, as a kill or a full disk leaves a file LIGGGHTS was writing."""
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * fraction)])


@pytest.fixture(scope="module")
def finished(packed: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:  # noqa: F811
    case = copy_case(packed, tmp_path_factory.mktemp("faults") / "finished")
    result = collapse("run", str(case))
    assert result.returncode == 0, result.stderr
    return case


@pytest.mark.parametrize("fraction", [0.0, 0.01, 0.999])
def test_analyze_reads_up_to_a_dump_cut_while_written(finished: Path, tmp_path: Path, fraction: float) -> None:
    case = tmp_path / "cut"
    shutil.copytree(finished, case)
    last = dump_files(case / DUMP_DIR)[-1]
    cut(last, fraction)
    if fraction > 0:  # the library's reader stays strict unless told otherwise (an empty file has no frames)
        with pytest.raises(DumpFormatError):
            list(read_frames(case / DUMP_DIR))
    result = collapse("analyze", str(case))
    assert result.returncode == 0, result.stderr
    assert f"note: skipped the incomplete dump {last.name}" in result.stdout
    series = pd.read_csv(case / "post/series.csv")
    assert len(series) == len(final_steps()) - 1  # every complete frame, and only those


def test_resume_passes_over_a_restart_cut_while_written(packed: Path, tmp_path: Path) -> None:  # noqa: F811
    """A kill while LIGGGHTS writes run.<S>.restart leaves it short; LIGGGHTS would read a file short by its
    last atoms without a word. No thermo row reached S, so --resume starts from the restart before it.
    (Before the kill, `collapse analyze` of the running case reads what is written and says the run goes on.)"""
    case = long_case(packed, tmp_path / "killed", end_time=3.0)  # ~100 s of release: it is killed long before
    process = subprocess.Popen([str(COLLAPSE), "run", str(case)], start_new_session=True, stderr=subprocess.PIPE)
    deadline = time.time() + 300
    while len(CasePaths(case).restarts()) < 2 and time.time() < deadline:
        time.sleep(0.1)
    during = collapse("analyze", str(case))  # while the run goes on: the frames written so far
    assert during.returncode == 0, during.stderr
    assert f"note: a run of {case} is going" in during.stdout
    kill(process)
    complete = latest_restart(case)
    assert complete is not None
    steps = [output_step(p) for p in CasePaths(case).restarts()]
    torn = case / RESTART_DIR / f"run.{steps[-1] + steps[1] - steps[0]}.restart"
    torn.write_bytes(complete.read_bytes()[:-100])  # the file LIGGGHTS was writing at the kill
    assert latest_restart(case) == complete
    plan = collapse("run", str(case), "--resume", "--dry-run")
    assert plan.returncode == 0, plan.stderr
    assert f"-var restart_file post/restart/{complete.name}" in plan.stdout
    assert torn.exists()  # passed over, not deleted


def test_killed_at_random_moments_loses_no_complete_frame_and_resumes(packed: Path, tmp_path: Path) -> None:  # noqa: F811
    """Up to six SIGKILLs at random moments of the release (the first after its first complete restart, so that
    there is something to resume): after each, `collapse analyze` reads every complete frame, no whole frame is
    lost (those after the restart a run resumed from were moved to archive/ before it wrote them again), and a
    complete restart is found; the last resume finishes the run with every frame."""
    case = long_case(packed, tmp_path / "killed", end_time=1.0)  # long enough for 3 kills on a fast machine
    rng = random.Random(20261217)
    dt = long_scene().dt
    kills = 0
    for attempt in range(6):
        kept = set(complete_frames(case))
        args = ["run", str(case), *(["--resume"] if attempt else [])]
        logs = {log: log.read_bytes() for log in (case / "logs").glob("release*.log")}
        process = subprocess.Popen([str(COLLAPSE), *args], start_new_session=True, stderr=subprocess.PIPE, text=True)
        deadline = time.time() + 300
        while (
            process.poll() is None
            and time.time() < deadline
            and (latest_restart(case) is None or len(list((case / "logs").glob("release*.log"))) == len(logs))
        ):
            time.sleep(0.05)  # until LIGGGHTS runs (the first time: until there is something to resume)
        time.sleep(rng.uniform(0.0, 2.0))
        if process.poll() is not None:  # it finished before the kill
            break
        kill(process)
        kills += 1
        assert all(log.read_bytes() == text for log, text in logs.items()), "a run's log was written over"
        frames = complete_frames(case)
        assert kept <= set(frames) | archived_frames(case), f"attempt {attempt}: complete frames lost"
        result = collapse("analyze", str(case))
        assert result.returncode == 0, result.stderr
        series = pd.read_csv(case / "post/series.csv")
        assert (series["t"] / dt).round().astype(int).tolist() == sorted(set(frames))
        assert latest_restart(case) is not None
    assert kills >= 3
    if json.loads((case / "manifest.json").read_text())["status"] != "finished":
        final = collapse("run", str(case), "--resume")
        assert final.returncode == 0, final.stderr
    assert [frame.step for frame in read_frames(case / DUMP_DIR)] == final_steps(long_scene(1.0))
    assert json.loads((case / "manifest.json").read_text())["status"] == "finished"


@pytest.fixture
def small_disk(tmp_path: Path):
    """A 3 MB tmpfs that the test mounts and unmounts (root only): a disk that fills during the run."""
    mount = tmp_path / "disk"
    mount.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a small tmpfs needs root")
    result = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mount)], capture_output=True)
    if result.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {result.stderr.decode().strip()}")
    yield mount
    subprocess.run(["umount", "-l", str(mount)], check=False)


def test_a_full_disk_stops_the_run_keeps_its_outputs_and_it_resumes(packed: Path, small_disk: Path) -> None:  # noqa: F811
    case = long_case(packed, small_disk / "case")
    result = collapse("run", str(case))
    assert result.returncode == 2
    line = next(line for line in result.stderr.splitlines() if line.startswith("error: "))
    assert f"{case.resolve()} has" in line and "MB free" in line and "--resume" in line
    frames = complete_frames(case)
    assert frames and len(frames) == len(dump_files(case / DUMP_DIR))  # every dump written is whole
    assert latest_restart(case) is not None
    manifest = json.loads((case / "manifest.json").read_text())
    assert manifest["status"] == "interrupted" and manifest["commands"][-1]["exit_status"] == "disk full"
    subprocess.run(["mount", "-o", "remount,size=64m", str(small_disk)], check=True)  # space freed
    resumed = collapse("run", str(case), "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert [frame.step for frame in read_frames(case / DUMP_DIR)] == final_steps(long_scene())
    assert set(frames) <= set(complete_frames(case))
