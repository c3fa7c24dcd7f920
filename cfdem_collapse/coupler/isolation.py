"""Hosting LIGGGHTS in a child process, so that a script error does not end the caller.

LIGGGHTS ends the process that hosts it on a script error (``Error::all`` calls ``exit(1)``,
``Error::one`` calls ``MPI_Abort``; error.cpp), leaving only an ``ERROR:`` line in its screen
file. `run_isolated` therefore calls a function that hosts `Liggghts` in a fresh ``spawn``
child and turns such an ending into a `LiggghtsError` that carries that line (`screen_error`);
`check_script` dry-runs a script this way. A spawned child also keeps libliggghts (and the VTK
it links) out of the caller's process. Details: docs/coupler.md, "LIGGGHTS as a library".
"""

from __future__ import annotations

import multiprocessing
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

from cfdem_collapse.coupler.dem_library import Liggghts, LiggghtsError

__all__ = ["check_script", "run_isolated", "screen_error"]

_ERROR_LINE = re.compile(r"^ERROR(?: on proc \d+)?: .*$", re.MULTILINE)

T = TypeVar("T")


def screen_error(screen: Path) -> str | None:
    """The first ``ERROR: ...`` line LIGGGHTS wrote to a screen/log file, or None."""
    try:
        text = Path(screen).read_text(errors="replace")
    except OSError:
        return None
    match = _ERROR_LINE.search(text)
    return match.group(0) if match else None


def _child(func: Callable[..., T], args: tuple[Any, ...], conn: Any) -> None:
    try:
        result = func(*args)
    except Exception as exc:  # noqa: BLE001 - a Python error in the child: send it back
        conn.send((False, repr(exc)))
        raise SystemExit(2) from None
    conn.send((True, result))


def run_isolated(
    func: Callable[..., T],
    *args: Any,
    screens: Sequence[Path] = (),
    timeout: float | None = None,
) -> T:
    """Call ``func(*args)`` in a fresh (``spawn``) child process and return its picklable result.

    Use it to host LIGGGHTS safely: if LIGGGHTS exits or aborts the child on a script error, this
    raises `LiggghtsError` carrying the ``ERROR:`` line found in ``screens`` (the ``log``/screen files
    the child's `Liggghts` instances write) and the exit status, instead of killing the caller.
    ``func`` must be importable (module level). ``spawn`` is used because forking a process in
    which MPI is initialised is unsafe with Open MPI.
    """
    ctx = multiprocessing.get_context("spawn")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(func, args, child))
    proc.start()
    child.close()
    try:
        got: tuple[bool, Any] | None = None
        if parent.poll(timeout):
            try:
                got = parent.recv()
            except EOFError:
                got = None  # the child died without sending (LIGGGHTS exit/abort, crash)
        proc.join(None if got is not None else 5 if timeout is not None else None)
        if proc.is_alive():
            proc.kill()
            proc.join()
            raise LiggghtsError(f"hosted LIGGGHTS did not finish within {timeout} s")
    finally:
        parent.close()
    if got is not None and got[0]:
        return got[1]
    message = next((m for m in (screen_error(s) for s in screens) if m), None)
    if got is not None:
        raise LiggghtsError(f"hosted run raised {got[1]}")
    raise LiggghtsError(
        f"hosted LIGGGHTS ended the process (exit status {proc.exitcode}): {message or 'no ERROR line'}"
    )


def _execute_script(cwd: str, log: str, script: str, run0: bool) -> int:
    with Liggghts(Path(cwd), Path(log)) as lmp:
        lmp.file(script)
        if run0:
            lmp.run(0)
        return lmp.n_atoms


def check_script(script: Path | str, cwd: Path, log: Path, *, run0: bool = True, timeout: float | None = 300) -> int:
    """Dry-run an input script in a child process (`run_isolated`); return its atom count.

    ``run0`` adds a ``run 0`` (init + setup: catches errors that only show up there, e.g. a missing
    ``atom_modify map`` for couple/cfd). Raises `LiggghtsError` with LIGGGHTS' ``ERROR:`` line if the
    script would have terminated the host. Note that the script really executes (``shell``, ``write_*``
    and ``log`` commands touch files relative to ``cwd``).
    """
    return run_isolated(
        _execute_script,
        str(Path(cwd).resolve()),
        str(Path(log).resolve()),
        str(script),
        run0,
        screens=[Path(log)],
        timeout=timeout,
    )
