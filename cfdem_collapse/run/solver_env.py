"""Environment of the Debian solvers (LIGGGHTS, Open MPI, OpenFOAM v1912) and OpenFOAM utility calls.

Debian's OpenFOAM v1912 binaries are on PATH and need no library path, but
every one of them reads the global etc/controlDict and aborts ("Could not
find mandatory etc entry ... 'controlDict'") unless WM_PROJECT_DIR points at
/usr/share/openfoam. Sourcing /usr/share/openfoam/etc/bashrc sets it too but
prints errors (it calls bin/foamEtcFile, which Debian does not ship), so
foam_env sets that one variable. Open MPI refuses to start as root unless
told, so as root the two OMPI_ALLOW_RUN_AS_ROOT* variables are set.
"""

from __future__ import annotations

import os
import subprocess
from collections.abc import Sequence
from pathlib import Path

__all__ = ["DEBIAN_FOAM_DIR", "foam_env", "mpi_env", "run_foam"]

#: Debian's OpenFOAM v1912 project directory (holds etc/controlDict).
DEBIAN_FOAM_DIR = Path("/usr/share/openfoam")


def mpi_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """`base` (default os.environ) plus, as root, Open MPI's permission to run as root."""
    env = dict(os.environ if base is None else base)
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
        env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    return env


def foam_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment for OpenFOAM utilities and mpirun (see module docstring).

    An OpenFOAM environment already sourced by the user is left as it is.
    """
    env = mpi_env(base)
    if "WM_PROJECT_DIR" not in env and (DEBIAN_FOAM_DIR / "etc" / "controlDict").is_file():
        env["WM_PROJECT_DIR"] = str(DEBIAN_FOAM_DIR)
    return env


def run_foam(args: Sequence[str | Path], case: Path, timeout: float | None = 600.0) -> subprocess.CompletedProcess[str]:
    """Run an OpenFOAM utility (e.g. ["blockMesh"]) in the case directory `case`.

    cwd = case with PWD set to match (OpenFOAM otherwise prints a warning on
    stdout, which corrupts `foamDictionary -value`), stdin closed, output
    captured as text. The exit status is not checked: callers inspect it.
    """
    env = foam_env()
    env["PWD"] = str(Path(case).resolve())
    return subprocess.run(
        [str(a) for a in args],
        cwd=case,
        env=env,
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
