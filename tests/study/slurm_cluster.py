"""A real single-node Slurm cluster for the tests: munged, slurmctld and slurmd in a scratch folder.

Needs Debian's slurm-wlm and munge (the Makefile installs them) and root (slurmd
starts jobs as their user). Everything the daemons write (key, socket, state,
spool, logs, pid files) stays in the scratch folder; stop() ends exactly the
daemons start() launched, by their pid files.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

DAEMONS = ("munged", "slurmctld", "slurmd")
CLIENTS = ("sbatch", "squeue", "scontrol", "mungekey")


def missing() -> list[str]:
    """Binaries the cluster needs that are not installed."""
    return [name for name in (*DAEMONS, *CLIENTS) if shutil.which(name) is None]


@dataclass
class Cluster:
    root: Path
    conf: Path
    pid_files: dict[str, Path]

    @property
    def env(self) -> dict[str, str]:
        return {"SLURM_CONF": str(self.conf)}


def _slurm_conf(root: Path, host: str, cpus: int, munge_socket: Path) -> str:
    return "\n".join(
        [
            "ClusterName=studytest",
            f"SlurmctldHost={host}",
            f"AuthInfo=socket={munge_socket}",
            "ProctrackType=proctrack/linuxproc",
            "TaskPlugin=task/none",
            "SelectType=select/cons_tres",
            "SelectTypeParameters=CR_Core",
            "AccountingStorageType=accounting_storage/none",
            "JobAcctGatherType=jobacct_gather/none",
            "JobCompType=jobcomp/none",
            "MpiDefault=none",
            "ReturnToService=2",
            "SlurmUser=root",
            "SlurmdUser=root",
            f"StateSaveLocation={root}/state",
            f"SlurmdSpoolDir={root}/spool",
            f"SlurmctldPidFile={root}/slurmctld.pid",
            f"SlurmdPidFile={root}/slurmd.pid",
            f"SlurmctldLogFile={root}/slurmctld.log",
            f"SlurmdLogFile={root}/slurmd.log",
            "SlurmctldPort=16817",
            "SlurmdPort=16818",
            "KillWait=5",
            "MinJobAge=2",
            f"NodeName={host} CPUs={cpus} State=UNKNOWN",
            f"PartitionName=debug Nodes={host} Default=YES MaxTime=INFINITE State=UP",
            "",
        ]
    )


def _wait_for(check, timeout: float, what: str, log: Path | None = None) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline:
        if check():
            return
        time.sleep(0.2)
    tail = log.read_text()[-2000:] if log is not None and log.exists() else ""
    raise RuntimeError(f"{what} did not come up within {timeout} s\n{tail}")


def start(root: Path) -> Cluster:
    """Start munged, slurmctld and slurmd; returns when the node is idle."""
    host = socket.gethostname()
    for sub in ("state", "spool", "munge"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    key, munge_socket = root / "munge" / "munge.key", root / "munge" / "munge.socket"
    subprocess.run(["mungekey", "-c", "-k", str(key)], check=True, capture_output=True)
    os.chmod(key, 0o600)
    pid_files = {"munged": root / "munge" / "munged.pid"}
    subprocess.run(
        [
            "munged",
            "--force",
            f"--key-file={key}",
            f"--socket={munge_socket}",
            f"--pid-file={pid_files['munged']}",
            f"--log-file={root / 'munge' / 'munged.log'}",
            f"--seed-file={root / 'munge' / 'munged.seed'}",
        ],
        check=True,
        capture_output=True,
    )
    conf = root / "slurm.conf"
    conf.write_text(_slurm_conf(root, host, os.cpu_count() or 1, munge_socket))
    env = {**os.environ, "SLURM_CONF": str(conf)}
    cluster = Cluster(root, conf, pid_files)
    try:
        for daemon in ("slurmctld", "slurmd"):
            subprocess.run([daemon, "-f", str(conf)], check=True, capture_output=True, env=env)
            pid_files[daemon] = root / f"{daemon}.pid"

        def idle() -> bool:
            out = subprocess.run(["sinfo", "-h", "-o", "%T"], capture_output=True, text=True, env=env).stdout
            return out.strip() == "idle"

        _wait_for(idle, 60, "the Slurm node", root / "slurmd.log")
    except BaseException:
        stop(cluster)
        raise
    return cluster


def stop(cluster: Cluster) -> None:
    """SIGTERM to each daemon this cluster started (read from its pid file), then wait for it to go."""
    for name in reversed(DAEMONS):
        pid_file = cluster.pid_files.get(name)
        if pid_file is None or not pid_file.exists():
            continue
        pid = int(pid_file.read_text().split()[0])
        try:
            os.kill(pid, signal.SIGTERM)
        except ProcessLookupError:
            continue
        deadline = time.time() + 20
        while time.time() < deadline:
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                break
            time.sleep(0.1)
