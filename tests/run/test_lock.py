"""A case is locked while it runs: a second run, --resume or --force refuses and names the holder."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cfdem_collapse.case.paths import CasePaths
from cfdem_collapse.case.render import render_case
from cfdem_collapse.errors import LockError
from cfdem_collapse.run import engines, lock, processes
from tests.conftest import COLLAPSE, collapse
from tests.run.test_runner import tiny_scene

pytestmark = pytest.mark.solver


def wait_for(condition, process: subprocess.Popen[str], timeout: float = 300) -> None:
    """Poll `condition` until it holds; fail if the process ends first or the time runs out."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def test_second_run_of_a_running_case_is_refused(tmp_path: Path) -> None:
    case = tmp_path / "tiny"
    render_case(tiny_scene(), case)
    paths = CasePaths(case)
    first = subprocess.Popen(
        [str(COLLAPSE), "run", str(case)], stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    wait_for(lambda: paths.manifest.exists() and json.loads(paths.manifest.read_text())["status"] == "running", first)
    holder = json.loads(paths.lock.read_text())
    assert holder["pid"] == first.pid and holder["host"] == socket.gethostname()

    os.killpg(first.pid, signal.SIGSTOP)  # the run holds its lock, alive, while the others try (it cannot end first)
    try:
        for extra in ([], ["--resume"], ["--force"]):
            second = collapse("run", str(case), *extra)
            assert second.returncode == 2, second.stderr
            assert f"pid {first.pid} on host {socket.gethostname()}" in second.stderr, second.stderr
            assert second.stderr.startswith("error: ") and "Traceback" not in second.stderr
    finally:
        os.killpg(first.pid, signal.SIGCONT)

    _, stderr = first.communicate(timeout=600)
    assert first.returncode == 0, stderr
    assert not paths.lock.exists()
    manifest = json.loads(paths.manifest.read_text())
    assert manifest["status"] == "finished" and len(manifest["commands"]) == 2  # the refused runs ran nothing
    assert manifest["versions"]["liggghts"].startswith("LIGGGHTS-PUBLIC 3.8")


def test_manifest_records_mpirun_where_it_launches(tmp_path: Path) -> None:
    case = tmp_path / "tiny"
    scene = tiny_scene()
    render_case(scene, case)
    parallel = engines.engine_commands(case, scene, engines.RunOptions(engine=engines.Engine.LIGGGHTS, n_procs=2))
    assert processes.mpirun_version(parallel)["mpirun"].startswith("mpirun (Open MPI) 4")
    serial = engines.engine_commands(case, scene, engines.RunOptions(engine=engines.Engine.LIGGGHTS, n_procs=1))
    assert processes.mpirun_version(serial) == {}


def dead_pid() -> int:
    """The pid of a process that has ended (and been reaped)."""
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def write_lock(case: Path, host: str, pid: int, **extra: object) -> Path:
    case.mkdir(parents=True, exist_ok=True)
    path = CasePaths(case).lock
    path.write_text(json.dumps({"host": host, "pid": pid, "started": "2026-01-01T00:00:00+00:00", **extra}))
    return path


def test_stale_lock_is_taken_over(tmp_path: Path) -> None:
    pid = dead_pid()
    write_lock(tmp_path, socket.gethostname(), pid)
    messages: list[str] = []
    with lock.case_lock(tmp_path, notify=messages.append) as held:
        assert json.loads(held.read_text())["pid"] == os.getpid()
        assert len(messages) == 1 and f"stale lock of pid {pid}" in messages[0]
    assert not held.exists()


def test_lock_of_a_reused_pid_is_stale(tmp_path: Path) -> None:
    """The holder died and its pid went to another process: pid 1 is alive, but not the recorded process."""
    assert lock.process_identity(os.getpid()) != lock.process_identity(1)
    write_lock(tmp_path, socket.gethostname(), 1, process=lock.process_identity(os.getpid()))
    messages: list[str] = []
    with lock.case_lock(tmp_path, notify=messages.append):
        assert len(messages) == 1 and "stale lock of pid 1 " in messages[0]


def test_live_lock_refuses(tmp_path: Path) -> None:
    parent = lock.process_identity(os.getppid())  # a process that is alive, recorded as the lock records it
    write_lock(tmp_path, socket.gethostname(), os.getppid(), process=parent)
    with pytest.raises(LockError, match=f"being run by pid {os.getppid()}") as info:
        lock.acquire(tmp_path)
    assert info.value.pid == os.getppid() and info.value.host == socket.gethostname()


def test_lock_of_another_host_says_how_to_clear_it(tmp_path: Path) -> None:
    path = write_lock(tmp_path, "node-17.cluster", 4242)
    with pytest.raises(LockError) as info:
        lock.acquire(tmp_path)
    assert "pid 4242 on host node-17.cluster" in str(info.value) and f"delete {path}" in str(info.value)
    assert path.exists()  # never removed from here


def test_processes_racing_for_a_lock_one_wins(tmp_path: Path) -> None:
    """Four processes try at once (released by a barrier file); exactly one gets the lock, and holds it
    until all have answered (a file tells it to stop), so no latecomer can find it stale."""
    go, stop = tmp_path / "go", tmp_path / "stop"
    script = (
        "import time, pathlib\n"
        "from cfdem_collapse.run import lock\n"
        "from cfdem_collapse.errors import LockError\n"
        f"go, stop = pathlib.Path({str(go)!r}), pathlib.Path({str(stop)!r})\n"
        "while not go.exists(): time.sleep(0.001)\n"
        "try:\n"
        f"    lock.acquire(pathlib.Path({str(tmp_path)!r})); print('won', flush=True)\n"
        "    while not stop.exists(): time.sleep(0.01)\n"
        "except LockError: print('refused', flush=True)\n"
    )
    racers = [subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True) for _ in range(4)]
    go.touch()
    answers = sorted(r.stdout.readline().strip() for r in racers if r.stdout is not None)
    stop.touch()
    for racer in racers:
        racer.communicate(timeout=60)
    assert answers == ["refused"] * 3 + ["won"]
