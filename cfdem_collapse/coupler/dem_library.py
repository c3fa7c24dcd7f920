"""ctypes binding to LIGGGHTS 3.8.0's C library API (Debian's ``libliggghts.so.3``): one instance per `Liggghts`.

`Liggghts` opens an instance, feeds it scripts and commands, runs it, and reads and writes its
per-atom arrays (x, v, radius, ...) and the arrays that ``fix couple/cfd/force[/implicit]``
registers (``dragforce``; with ``/implicit`` also ``Ksl`` and ``uf``): the DEM half of the
built-in coupler, driven the way CFDEMcoupling drives LIGGGHTS.

Sources: LIGGGHTS' ``library.h`` / ``library.cpp`` (``lammps_open_no_mpi``, ``lammps_open``,
``lammps_close``, ``lammps_file``, ``lammps_command``, ``lammps_extract_global``,
``lammps_extract_atom``, ``lammps_extract_fix``), ``lammps.h`` (the ``LAMMPS`` members read on
MPI ranks > 0) and ``fix_cfd_coupling_force_implicit.cpp`` (the coupling arrays). How LIGGGHTS
behaves as a library (errors end the process, the working directory, atom order, ``pre no``
runs): docs/coupler.md, "LIGGGHTS as a library". To host it without risking the caller, see
`cfdem_collapse.coupler.isolation`.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import re
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from functools import cache
from pathlib import Path
from typing import Any, NamedTuple, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["LIBRARY_ENV", "AtomViews", "Liggghts", "LiggghtsError", "find_library", "flush_c_stdio"]

#: Environment variable that overrides the library path.
LIBRARY_ENV = "CFDEM_LIGGGHTS_LIB"
_DEFAULT_LIBRARY = "/usr/lib/x86_64-linux-gnu/libliggghts.so.3"


class LiggghtsError(RuntimeError):
    """A LIGGGHTS call that cannot be made, or a hosted LIGGGHTS that ended with an error."""


def find_library() -> str:
    """Path of the LIGGGHTS shared library: ``$CFDEM_LIGGGHTS_LIB``, else the Debian path, else ld's search."""
    env = os.environ.get(LIBRARY_ENV)
    if env:
        return env
    if Path(_DEFAULT_LIBRARY).exists():
        return _DEFAULT_LIBRARY
    found = ctypes.util.find_library("liggghts")
    if found is None:
        raise LiggghtsError(f"libliggghts not found: install libliggghts3 or set {LIBRARY_ENV}")
    return found


@cache
def _libc() -> ctypes.CDLL:
    """The C library's stdio calls on LIGGGHTS' FILE streams, with their argument types."""
    libc = ctypes.CDLL(None)
    vp = ctypes.c_void_p
    libc.fflush.argtypes, libc.fileno.argtypes = [vp], [vp]
    libc.fseek.argtypes = [vp, ctypes.c_long, ctypes.c_int]
    libc.fopen.argtypes, libc.fopen.restype = [ctypes.c_char_p, ctypes.c_char_p], vp
    return libc


def flush_c_stdio() -> None:
    """``fflush(NULL)``: write out every C stdio buffer of this process (LIGGGHTS' screen and log files)."""
    _libc().fflush(None)


_lib_cache: dict[str, ctypes.CDLL] = {}


def _load(path: str) -> ctypes.CDLL:
    if path in _lib_cache:
        return _lib_cache[path]
    # RTLD_GLOBAL: Open MPI's dlopen'ed components need libmpi's symbols globally visible.
    lib = ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
    vp, cp = ctypes.c_void_p, ctypes.c_char_p
    lib.lammps_open_no_mpi.argtypes = [ctypes.c_int, ctypes.POINTER(cp), ctypes.POINTER(vp)]
    lib.lammps_open_no_mpi.restype = None
    # Open MPI's MPI_Comm is a pointer (ompi_communicator_t *): mpi4py's handle value, passed by value
    lib.lammps_open.argtypes = [ctypes.c_int, ctypes.POINTER(cp), vp, ctypes.POINTER(vp)]
    lib.lammps_open.restype = None
    lib.lammps_close.argtypes = [vp]
    lib.lammps_close.restype = None
    lib.lammps_file.argtypes = [vp, cp]
    lib.lammps_file.restype = None
    lib.lammps_command.argtypes = [vp, cp]
    lib.lammps_command.restype = vp  # points into LIGGGHTS' own buffer: never freed by us
    lib.lammps_extract_global.argtypes = [vp, cp]
    lib.lammps_extract_global.restype = vp
    lib.lammps_extract_atom.argtypes = [vp, cp]
    lib.lammps_extract_atom.restype = vp
    lib.lammps_extract_fix.argtypes = [vp, cp, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int]
    lib.lammps_extract_fix.restype = vp
    _lib_cache[path] = lib
    return lib


_DOUBLE = ctypes.sizeof(ctypes.c_double)
#: Members of LIGGGHTS 3.8's ``class LAMMPS`` (lammps.h), counted in pointers: 14 class pointers,
#: then ``MPI_Comm world`` (a pointer in Open MPI), ``FILE *infile``, ``FILE *screen``.
_WORLD_MEMBER, _SCREEN_MEMBER = 14, 16


#: Screen lines that every ``run N pre no post no`` of a coupled run repeats (stripped): couple/cfd's "CFD Coupling
#: established at step N", finish.cpp's "Loop time of ..." and blank lines; `compact_screen` drops them, and keeps
#: only the last of the thermo headers ("Step ...") and rows (numbers only).
_REPEATED_LINE = re.compile(rb"(CFD Coupling established at step \d+|Loop time of .*)?")
_NUMBER = re.compile(rb"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?|[-+]?(nan|inf)", re.IGNORECASE)


def _is_thermo_row(line: bytes) -> bool:
    """A thermo row: an integer (the step) then numbers, as thermo.cpp prints them."""
    words = line.split()
    return bool(words) and words[0].isdigit() and all(_NUMBER.fullmatch(w) for w in words)


def _compacted_screen(text: bytes, header: bytes = b"") -> tuple[bytes, bytes]:
    """The screen text of a series of short runs without what each run repeats (see `Liggghts.compact_screen`):
    every other line in order, then the last thermo header (unless it is ``header``, the one kept before) and the
    last thermo row; and the last header."""
    kept, last, row = [], header, b""
    for line in text.splitlines(keepends=True):
        stripped = line.strip()
        if _REPEATED_LINE.fullmatch(stripped):
            continue
        if stripped.startswith(b"Step "):
            last = line
        elif _is_thermo_row(stripped):
            row = line
        else:
            kept.append(line)
    return b"".join([*kept, b"" if last == header else last, row]), last


class AtomViews(NamedTuple):
    """Views (no copies) on one rank's per-atom arrays, local order; see `Liggghts.views`."""

    x: NDArray[np.float64]  #: (n_local, 3) positions, m
    v: NDArray[np.float64]  #: (n_local, 3) velocities, m/s
    radius: NDArray[np.float64]  #: (n_local,) m
    dragforce: NDArray[np.float64]  #: (n_local, 3) explicit fluid force, N
    ksl: NDArray[np.float64]  #: (n_local,) implicit drag coefficient K_i, kg/s
    uf: NDArray[np.float64]  #: (n_local, 3) fluid velocity at the particle, m/s


class Liggghts:
    """One LIGGGHTS instance hosted in this process: serial, or this rank's part of an MPI run (``comm``).

    Parameters
    ----------
    cwd:
        Directory that relative paths in scripts and commands are resolved against (``CFD/`` for a
        CFDEM-style coupled script). The process cwd is switched to it around every LIGGGHTS call
        (process-global state: do not use instances from several threads).
    log:
        File that receives LIGGGHTS' screen output (``-screen``): thermo, warnings and, before the
        process dies, the ``ERROR:`` line (read it back with `isolation.screen_error`).
    logfile:
        LIGGGHTS ``-log`` file, or None for ``-log none`` (a script's ``log`` command still works).
    args:
        Further command-line arguments, e.g. ``["-var", "n", "10"]``.
    library:
        Path of ``libliggghts.so``; default `find_library`.
    comm:
        An mpi4py communicator whose ranks together host one LIGGGHTS (``lammps_open``); None: this
        process alone (``lammps_open_no_mpi``). Every rank of ``comm`` must make the same calls.

    Array accessors return **copies** (float64 / int32) in the current **local order**; that order
    is valid until the next `run`/`command`/`file`. `set_coupling` writes in that same order.
    Use one instance per process: later ones work but print LIGGGHTS' style-collision warnings.
    A script error in any LIGGGHTS call ends the whole process (LIGGGHTS calls ``exit(1)``; no
    Python exception): host it in a child process with `isolation.run_isolated`.
    """

    def __init__(
        self,
        cwd: Path,
        log: Path,
        *,
        logfile: Path | None = None,
        args: Sequence[str] = (),
        library: str | None = None,
        comm: Any = None,
    ) -> None:
        self.cwd = Path(cwd).resolve()
        self.log = Path(log).resolve()
        self.logfile = None if logfile is None else Path(logfile).resolve()
        self._lib = _load(library or find_library())
        self._handle: ctypes.c_void_p | None = None
        self._needs_setup = True  # a command/file since the last run -> next run must use "pre yes"
        self._has_run = False  # the first run re-creates the coupling arrays (values written before are lost)
        self._screen_owner = comm is None or comm.rank == 0  # LIGGGHTS opens -screen on rank 0 only
        self._screen_compacted = 0  # bytes of the screen file already compacted (`compact_screen`)
        self._screen_header = b""  # the thermo header last kept there
        # a file, never "-screen none": that leaves LIGGGHTS' screen NULL, which several fixes write to unguarded
        argv = ["liggghts", "-screen", str(self.log), "-log", "none" if self.logfile is None else str(self.logfile)]
        argv += [str(a) for a in args]
        c_argv = (ctypes.c_char_p * (len(argv) + 1))(*[a.encode() for a in argv], None)
        handle = ctypes.c_void_p()
        self.log.parent.mkdir(parents=True, exist_ok=True)
        with self._in_cwd():
            if comm is None:
                self._lib.lammps_open_no_mpi(len(argv), c_argv, ctypes.byref(handle))
            else:
                from mpi4py import MPI

                self._lib.lammps_open(len(argv), c_argv, ctypes.c_void_p(MPI._handleof(comm)), ctypes.byref(handle))
        if not handle.value:
            raise LiggghtsError("lammps_open returned no instance")
        self._handle = handle
        if comm is not None and comm.rank > 0:
            from mpi4py import MPI

            self._open_rank_screen(
                MPI._handleof(comm), self.log.with_name(f"{self.log.stem}.rank{comm.rank}{self.log.suffix}")
            )

    def _open_rank_screen(self, comm_handle: int, path: Path) -> None:
        """Give this rank (> 0) a screen file of its own.

        LIGGGHTS opens ``-screen`` on rank 0 only and leaves ``screen`` NULL elsewhere, where
        ``couple/cfd/force/implicit`` then writes to it unguarded (a segfault). The layout of
        ``LAMMPS`` is checked against the communicator's handle before anything is written.
        """
        members = ctypes.cast(self._h(), ctypes.POINTER(ctypes.c_void_p))
        if members[_WORLD_MEMBER] != comm_handle:
            raise LiggghtsError("libliggghts' LAMMPS class does not have the layout of LIGGGHTS 3.8's lammps.h")
        if members[_SCREEN_MEMBER]:
            return
        stream = _libc().fopen(str(path).encode(), b"w")
        if not stream:
            raise LiggghtsError(f"cannot open the screen file {path}")
        members[_SCREEN_MEMBER] = stream

    # ---------------------------------------------------------------- lifecycle
    def close(self) -> None:
        """Destroy the instance and flush its output. MPI stays initialised for the process.

        LIGGGHTS closes its ``-log`` file here but never closes the ``-screen`` file (serial
        ``~LAMMPS`` skips it): that FILE* leaks (one per instance) and its buffer is only written by
        `flush` (called here) or at process exit.
        """
        if self._handle is not None:
            with self._in_cwd():
                self._lib.lammps_close(self._handle)
            self._handle = None
            flush_c_stdio()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        return self._handle is None

    @contextmanager
    def _in_cwd(self) -> Iterator[None]:
        back = os.getcwd()
        os.chdir(self.cwd)
        try:
            yield
        finally:
            os.chdir(back)

    def _h(self) -> ctypes.c_void_p:
        if self._handle is None:
            raise LiggghtsError("LIGGGHTS instance is closed")
        return self._handle

    def flush(self) -> None:
        """Write LIGGGHTS' buffered screen/log output to the files now (C ``fflush(NULL)``)."""
        flush_c_stdio()

    def compact_screen(self) -> None:
        """Drop from the screen file what the runs since the last call repeated; on ranks > 0 nothing.

        A coupled run advances LIGGGHTS couplingInterval steps per `run`, and each run prints a thermo header and
        rows at its start and end, couple/cfd's "CFD Coupling established" and a "Loop time" line: four lines per
        coupling step, 400 MB for J19's viscous case (924 036 coupling steps). Of the text written since the last
        call this keeps every other line in order (warnings, write_restart's and print's lines), then the last
        thermo row, under its header unless that is the one kept last (`_compacted_screen`); what LIGGGHTS writes
        next follows them. An ``ERROR:`` line comes after the last call, when LIGGGHTS ends the process, and stays
        where `isolation.screen_error` finds it.
        """
        if not self._screen_owner:
            return
        libc = _libc()
        stream = ctypes.cast(self._h(), ctypes.POINTER(ctypes.c_void_p))[_SCREEN_MEMBER]
        target = os.readlink(f"/proc/self/fd/{libc.fileno(stream)}") if stream else ""
        if target == f"{self.log} (deleted)":  # removed while LIGGGHTS writes it: nothing left to compact
            return
        if Path(target) != self.log:
            raise LiggghtsError(f"LIGGGHTS' screen stream is not {self.log}: not the layout of LIGGGHTS 3.8's lammps.h")
        libc.fflush(stream)
        with self.log.open("r+b") as screen:
            screen.seek(self._screen_compacted)
            text, self._screen_header = _compacted_screen(screen.read(), self._screen_header)
            screen.seek(self._screen_compacted)
            screen.write(text)
            screen.truncate()
            end = screen.tell()
        if libc.fseek(stream, end, os.SEEK_SET) != 0:
            raise LiggghtsError(f"cannot move LIGGGHTS' screen stream to byte {end} of {self.log}")
        self._screen_compacted = end

    # ---------------------------------------------------------------- input
    def file(self, path: Path | str, *, processors: str | None = None) -> None:
        """Execute an input script (a relative path is resolved against `cwd`).

        ``processors`` replaces the arguments of the script's one ``processors`` command (e.g.
        ``"1 1 2"``) without touching the file: the script is then fed line by line, so it must not
        use ``&`` continuations or ``jump``/``label`` (refused with `LiggghtsError`).
        """
        self._needs_setup = True
        if processors is None:
            with self._in_cwd():
                self._lib.lammps_file(self._h(), str(path).encode())
            return
        lines = (self.cwd / path).read_text().splitlines()
        words = [line.split("#", 1)[0].split() for line in lines]
        grid_lines = [i for i, w in enumerate(words) if w and w[0] == "processors"]
        if len(grid_lines) != 1 or any(w and (w[-1].endswith("&") or w[0] in ("jump", "label")) for w in words):
            raise LiggghtsError(
                f"{path}: replacing the processor grid needs exactly one 'processors' line and no '&', jump or label "
                f"(found {len(grid_lines)} processors lines)"
            )
        lines[grid_lines[0]] = f"processors {processors}"
        for line in lines:
            self._command(line)

    def command(self, cmd: str) -> None:
        """Execute one input line. An invalid command terminates the process (see `Liggghts`)."""
        self._needs_setup = True
        self._command(cmd)

    def _command(self, cmd: str) -> None:
        with self._in_cwd():
            self._lib.lammps_command(self._h(), cmd.encode())

    def run(self, n_steps: int, *, pre: bool | None = None) -> None:
        """Advance ``n_steps`` DEM steps with ``run N pre yes|no post no``.

        ``pre=None`` (default): ``pre yes`` for the first run and after any `command`/`file`
        (LIGGGHTS needs init+setup after changes), else ``pre no``: the cheap continuation that
        reproduces one long run exactly. ``post no`` drops the timing breakdown from the screen file.
        """
        if n_steps < 0:
            raise ValueError("n_steps must be >= 0")
        if pre is None:
            pre = self._needs_setup
        self._command(f"run {int(n_steps)} pre {'yes' if pre else 'no'} post no")
        self._needs_setup = False
        self._has_run = True

    # ---------------------------------------------------------------- globals
    def _global(self, name: str, ctype: type[ctypes._SimpleCData]) -> Any:
        ptr = self._lib.lammps_extract_global(self._h(), name.encode())
        if not ptr:
            raise LiggghtsError(f"no global {name!r}")
        return ctypes.cast(ptr, ctypes.POINTER(ctype))[0]

    @property
    def n_atoms(self) -> int:
        """Global number of atoms (bigint)."""
        return int(self._global("natoms", ctypes.c_int64))

    @property
    def n_local(self) -> int:
        """Atoms owned by this process (= `n_atoms` in serial); the length of every per-atom array."""
        return int(self._global("nlocal", ctypes.c_int))

    @property
    def step(self) -> int:
        """Current time step number (``ntimestep``)."""
        return int(self._global("ntimestep", ctypes.c_int64))

    @property
    def dt(self) -> float:
        """DEM time step (s in SI units)."""
        return float(self._global("dt", ctypes.c_double))

    # ---------------------------------------------------------------- per-atom views (private)
    # Atom sorting and insertion reallocate the per-atom arrays: pointers are extracted on every call.
    def _rows_view(self, ptr: int | None, what: str, ncol: int = 3) -> NDArray[np.float64]:
        """A (nlocal, ncol) view on a ``double**`` whose rows are one contiguous block."""
        if not ptr:
            raise LiggghtsError(f"{what} is not available")
        n = self.n_local
        if n == 0:
            return np.empty((0, ncol))
        rows = ctypes.cast(ptr, ctypes.POINTER(ctypes.c_void_p))
        first, last = rows[0], rows[n - 1]
        if not first or last - first != (n - 1) * ncol * _DOUBLE:
            raise LiggghtsError(f"{what}: rows are not one contiguous block")
        return np.ctypeslib.as_array(ctypes.cast(first, ctypes.POINTER(ctypes.c_double)), shape=(n, ncol))

    def _vec_view(self, ptr: int | None, what: str, ctype: type[ctypes._SimpleCData] = ctypes.c_double) -> NDArray[Any]:
        if not ptr:
            raise LiggghtsError(f"{what} is not available")
        n = self.n_local
        if n == 0:
            return np.empty((0,), dtype=np.int32 if ctype is ctypes.c_int else np.float64)
        return np.ctypeslib.as_array(ctypes.cast(ptr, ctypes.POINTER(ctype)), shape=(n,))

    def _atom_ptr(self, name: str) -> int | None:
        return self._lib.lammps_extract_atom(self._h(), name.encode())

    def _fix_ptr(self, fix_id: str, vector: bool) -> int | None:
        # style 1 = per-atom; type 2 = array (double**), 1 = vector (double*)
        return self._lib.lammps_extract_fix(self._h(), fix_id.encode(), 1, 2 if vector else 1, 0, 0)

    def atom_array(self, name: str, *, ncol: int = 3) -> NDArray[np.float64]:
        """Copy of a ``double**`` per-atom array such as ``"x"``, ``"v"``, ``"f"``, ``"omega"``."""
        return self._rows_view(self._atom_ptr(name), f"atom array {name!r}", ncol).copy()

    def atom_vector(self, name: str, *, integer: bool = False) -> NDArray[Any]:
        """Copy of a per-atom vector: ``double*`` (``"radius"``, ``"rmass"``) or ``int*`` (``"type"``, ``"id"``)."""
        ctype = ctypes.c_int if integer else ctypes.c_double
        return self._vec_view(self._atom_ptr(name), f"atom vector {name!r}", ctype).copy()

    def write_atom_array(self, name: str, values: ArrayLike) -> None:
        """Overwrite a ``double**`` per-atom array (e.g. ``"v"``) in local order; shape (n_local, 3)."""
        view = self._rows_view(self._atom_ptr(name), f"atom array {name!r}")
        arr = np.asarray(values, dtype=np.float64)
        if arr.shape != view.shape:
            raise ValueError(f"{name}: shape {arr.shape}, expected {view.shape}")
        view[...] = arr

    def fix_array(self, fix_id: str) -> NDArray[np.float64]:
        """Copy of a per-atom vector property (``fix property/atom ... vector``), e.g. ``"dragforce"``, ``"uf"``."""
        return self._rows_view(self._fix_ptr(fix_id, True), f"per-atom array of fix {fix_id!r}").copy()

    def fix_vector(self, fix_id: str) -> NDArray[np.float64]:
        """Copy of a per-atom scalar property (``fix property/atom ... scalar``), e.g. ``"Ksl"``."""
        return self._vec_view(self._fix_ptr(fix_id, False), f"per-atom vector of fix {fix_id!r}").copy()

    # ---------------------------------------------------------------- zero-copy views
    def views(self, *, coupling: bool = True) -> AtomViews:
        """numpy views on LIGGGHTS' own per-atom arrays (x, v, radius; dragforce, Ksl, uf), local order.

        No copy: writing into ``dragforce``/``ksl``/``uf`` is writing into the arrays of
        ``couple/cfd/force/implicit`` (fix_cfd_coupling_force_implicit.cpp), exactly what
        `set_coupling` does. The views are valid only until the next `run`/`command`/`file` (atom
        sorting and insertion move the arrays): take them again after every run. ``coupling=False``
        (a script without the coupling fixes) leaves the three coupling views empty.
        """
        if coupling and not self._has_run:
            raise LiggghtsError(
                "coupling views before the first run: LIGGGHTS re-allocates and zeroes the couple/cfd/force* "
                "arrays in the first run's init/setup, so call run(0) first"
            )
        x = self._rows_view(self._atom_ptr("x"), "atom array 'x'")
        v = self._rows_view(self._atom_ptr("v"), "atom array 'v'")
        radius = self._vec_view(self._atom_ptr("radius"), "atom vector 'radius'")
        if not coupling:
            return AtomViews(x, v, radius, np.empty((0, 3)), np.empty(0), np.empty((0, 3)))
        return AtomViews(
            x,
            v,
            radius,
            self._rows_view(self._fix_ptr("dragforce", True), "dragforce (fix couple/cfd/force*)"),
            self._vec_view(self._fix_ptr("Ksl", False), "Ksl (fix couple/cfd/force/implicit)"),
            self._rows_view(self._fix_ptr("uf", True), "uf (fix couple/cfd/force/implicit)"),
        )

    # ---------------------------------------------------------------- public state (copies)
    def positions(self) -> NDArray[np.float64]:
        """(n_local, 3) copy of x, local order."""
        return self.atom_array("x")

    def velocities(self) -> NDArray[np.float64]:
        """(n_local, 3) copy of v, local order."""
        return self.atom_array("v")

    def radii(self) -> NDArray[np.float64]:
        """(n_local,) copy of radius, local order."""
        return self.atom_vector("radius")

    def types(self) -> NDArray[np.int32]:
        """(n_local,) copy of the atom types, local order."""
        return self.atom_vector("type", integer=True)

    def tags(self) -> NDArray[np.int32]:
        """(n_local,) copy of the atom IDs, local order (row i of every array belongs to atom tags()[i])."""
        return self.atom_vector("id", integer=True)

    # ---------------------------------------------------------------- CFD -> DEM
    def set_coupling(
        self,
        dragforce: ArrayLike,
        ksl: ArrayLike | None = None,
        uf: ArrayLike | None = None,
        *,
        update_force: bool = False,
    ) -> None:
        """Write the fluid's answer into the ``couple/cfd/force*`` per-atom arrays, local order.

        ``dragforce`` (n, 3) N: explicit force added to f every DEM step (both fix styles).
        ``ksl`` (n,) kg/s and ``uf`` (n, 3) m/s: only with ``couple/cfd/force/implicit``, which adds
        Ksl (uf - v) with the *current* v at every DEM step (or Crank-Nicolson in end_of_step).
        The rows must be in the order of the arrays read since the last `run`.

        Lag: a ``pre no`` run starts with the force of the previous run's last step, so its first
        half-kick still uses the *old* dragforce (and Ksl, uf); a particle held by dragforce = +m g
        written after a zero-drag step keeps v = -g dt/2. This is how CFDEMcoupling behaves (it issues
        ``run N pre no``). ``update_force=True`` removes the lag of the explicit part by adding
        (new - old) dragforce to LIGGGHTS' current ``f``; ``run(..., pre=True)`` removes all of it
        (re-evaluating every force, at about twice the cost of a short run).
        """
        if not self._has_run:
            raise LiggghtsError(
                "set_coupling before the first run: LIGGGHTS re-allocates and zeroes the couple/cfd/force* "
                "arrays in the first run's init/setup, so call run(0) first"
            )
        n = self.n_local
        targets: list[tuple[NDArray[np.float64], ArrayLike, tuple[int, ...], str]] = [
            (
                self._rows_view(self._fix_ptr("dragforce", True), "dragforce (fix couple/cfd/force*)"),
                dragforce,
                (n, 3),
                "dragforce",
            )
        ]
        if (ksl is None) != (uf is None):
            raise ValueError("give both ksl and uf, or neither")
        if ksl is not None and uf is not None:
            targets.append(
                (self._vec_view(self._fix_ptr("Ksl", False), "Ksl (fix couple/cfd/force/implicit)"), ksl, (n,), "ksl")
            )
            targets.append(
                (self._rows_view(self._fix_ptr("uf", True), "uf (fix couple/cfd/force/implicit)"), uf, (n, 3), "uf")
            )
        values = []
        for _, value, shape, name in targets:
            arr = np.asarray(value, dtype=np.float64)
            if arr.shape != shape:
                raise ValueError(f"{name}: shape {arr.shape}, expected {shape}")
            values.append(arr)
        if update_force:
            force = self._rows_view(self._atom_ptr("f"), "atom array 'f'")
            force += values[0] - targets[0][0]
        for (view, _, _, _), arr in zip(targets, values, strict=True):
            view[...] = arr
