"""The lock that keeps two `collapse run` processes off one case folder.

A run holds CASE/run.lock from before it touches the case until it ends. The
file records who holds it (host, pid, start time, command line) and appears
atomically, complete: the record is written to a private file, which os.link
then names run.lock; link fails if that name exists, so of two processes
racing for it exactly one succeeds (and this holds on NFS too, where
O_CREAT | O_EXCL did not always). A second run, `--resume` or `--force` finds the file and
refuses, naming the holder. A lock is stale when it was taken on this host by
a process that no longer exists (killed, machine rebooted), or whose pid now
belongs to another process (the record keeps the holder's boot id and start
time from /proc, which a reused pid does not share): the next run takes it over
and says so. A lock from another host cannot be checked from
here (the case folder may be on a shared file system), so the message says how
to clear it by hand. fcntl.flock would be released by the kernel on death,
but is not reliable on NFS, where studies and clusters keep their cases; a
file with the holder's name also tells the user who runs the case.
"""

from __future__ import annotations

import json
import os
import socket
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path

from cfdem_collapse.case.paths import CasePaths
from cfdem_collapse.errors import LockError

__all__ = ["acquire", "case_lock", "live_holder", "process_identity", "release"]


def _alive(pid: int) -> bool:
    """Whether a process with this pid exists on this host (signal 0 checks without signalling)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def process_identity(pid: int) -> str | None:
    """Boot id and start time of a process (/proc/<pid>/stat field 22, clock ticks after boot).

    With the host, this names one process for good: a pid is reused, boot id + start time are not.
    None where /proc cannot tell (not Linux, or the process is gone).
    """
    try:
        boot = Path("/proc/sys/kernel/random/boot_id").read_text().strip()
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    after_name = stat[stat.rindex(")") + 2 :].split()  # fields 3... (the command name may hold spaces)
    return f"{boot}/{after_name[22 - 3]}"


def _holds(pid: int, identity: object) -> bool:
    """Whether the recorded holder still runs: its pid is alive and, where recorded, is the same process."""
    if not _alive(pid):
        return False
    return identity is None or process_identity(pid) in (None, identity)


def _holder(lock: Path) -> dict[str, object]:
    try:
        return dict(json.loads(lock.read_text()))
    except (OSError, ValueError) as error:
        raise LockError(
            f"{lock} exists but cannot be read ({error}); if no run of this case is going on, delete it",
            path=lock,
        ) from None


def live_holder(case: Path) -> dict[str, object] | None:
    """Who holds the case's lock, if a process on this host holds it now (None: no lock, a stale one, or
    one taken on another host, which cannot be checked from here)."""
    lock = CasePaths(case).lock
    try:
        holder = dict(json.loads(lock.read_text()))
    except (OSError, ValueError):
        return None
    pid = holder.get("pid")
    here = holder.get("host") == socket.gethostname()
    return holder if here and isinstance(pid, int) and _holds(pid, holder.get("process")) else None


def _create(lock: Path) -> bool:
    """Create the lock file with this process as holder; False if it exists already."""
    record = {
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "process": process_identity(os.getpid()),
        "started": datetime.now(UTC).isoformat(timespec="seconds"),
        "command": sys.argv,
    }
    private = lock.with_name(f".{lock.name}.{record['host']}.{record['pid']}")
    private.write_text(json.dumps(record, indent=2))
    try:
        os.link(private, lock)
    except FileExistsError:
        return False
    finally:
        private.unlink()
    return True


def acquire(case: Path, notify: Callable[[str], None] = print) -> Path:
    """Take the case's lock or raise LockError naming its holder; returns the lock file.

    A stale lock (this host, pid gone) is moved aside atomically (one of two
    racing takers wins the rename) and taken over; `notify` gets a message.
    """
    lock = CasePaths(case).lock
    for _ in range(3):
        if _create(lock):
            return lock
        holder = _holder(lock)
        host, pid, started = holder.get("host"), holder.get("pid"), holder.get("started", "?")
        who = f"pid {pid} on host {host} (since {started})"
        if host != socket.gethostname():
            raise LockError(
                f"{case} is locked by {who}: if no run of this case is going on there, delete {lock}",
                path=lock,
                host=str(host),
                pid=int(pid) if isinstance(pid, int) else None,
            )
        if isinstance(pid, int) and _holds(pid, holder.get("process")):
            raise LockError(
                f"{case} is being run by {who}: wait for it to end, or stop it (kill -INT {pid}) and resume",
                path=lock,
                host=str(host),
                pid=pid,
            )
        stale = lock.with_name(f"{lock.name}.stale.{os.getpid()}")
        try:
            lock.rename(stale)
        except FileNotFoundError:
            continue  # another process took it over first: try again
        stale.unlink()
        notify(f"{lock}: stale lock of {who} (that process is gone, or its pid is another's now); taking it over")
    raise LockError(f"{lock}: could not take the lock (other processes keep taking it)", path=lock)


def release(lock: Path) -> None:
    """Remove the lock if this process holds it."""
    try:
        holder = json.loads(lock.read_text())
    except (OSError, ValueError):
        return
    if holder.get("pid") == os.getpid() and holder.get("host") == socket.gethostname():
        lock.unlink()


@contextmanager
def case_lock(case: Path, notify: Callable[[str], None] = print) -> Iterator[Path]:
    """Hold the case's lock for the duration of the block (see acquire)."""
    lock = acquire(case, notify)
    try:
        yield lock
    finally:
        release(lock)
