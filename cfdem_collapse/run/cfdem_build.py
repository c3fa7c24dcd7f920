"""Where CFDEMcoupling's cfdemSolverPiso is, and the environment it runs in.

CFDEMcoupling-PUBLIC is in no package registry. `make cfdem` builds it from source against Debian's
OpenFOAM v1912 and LIGGGHTS 3.8.0 into a prefix (default ``<checkout>/.cfdem``, or ``$CFDEM_PREFIX``):
``bin/cfdemSolverPiso``, ``lib/`` (the coupling library and ``liblmp_auto.so``, CFDEM's name for
Debian's libliggghts) and the stamp ``.built`` that the build writes last. A user's own CFDEMcoupling,
whose bashrc put ``cfdemSolverPiso`` on PATH, is used when no build is found in the prefix.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from cfdem_collapse.errors import RunError

__all__ = ["BUILD_HINT", "PREFIX_ENV", "SOLVER", "CfdemSolver", "default_prefix", "find_solver"]

#: Environment variable naming the build's prefix (the Makefile's CFDEM_PREFIX).
PREFIX_ENV = "CFDEM_PREFIX"
SOLVER = "cfdemSolverPiso"
#: Written by solvers/cfdem/build.sh when everything is built (source and patch checksums).
STAMP = ".built"
BUILD_HINT = (
    "build it with `make cfdem` (CFDEMcoupling-PUBLIC from source against Debian's OpenFOAM v1912, ~15 min; "
    f"prefix ${PREFIX_ENV} or <checkout>/.cfdem), or run the scene with --engine builtin"
)


def default_prefix() -> Path:
    """$CFDEM_PREFIX, else .cfdem in the checkout this package was installed from (editable install)."""
    if os.environ.get(PREFIX_ENV):
        return Path(os.environ[PREFIX_ENV])
    return Path(__file__).resolve().parents[2] / ".cfdem"


@dataclass(frozen=True)
class CfdemSolver:
    """cfdemSolverPiso: its executable and what its environment needs added (its library path)."""

    executable: Path
    lib: Path | None = None  #: the build's lib/ (None: a user's installation, environment already sourced)
    source: Path | None = None  #: the CFDEMcoupling-PUBLIC tree it was built from (tutorials/ inside), if known

    def env(self) -> dict[str, str]:
        """Variables to add to the solver's environment (LD_LIBRARY_PATH with the build's lib/)."""
        if self.lib is None:
            return {}
        inherited = os.environ.get("LD_LIBRARY_PATH", "")
        return {"LD_LIBRARY_PATH": f"{self.lib}:{inherited}" if inherited else str(self.lib)}

    def check(self) -> None:
        """Refuse a solver that cannot start: a library it links is not found (ldd), with how to rebuild."""
        result = subprocess.run(
            ["ldd", str(self.executable)],
            capture_output=True,
            text=True,
            env={**os.environ, **self.env()},
            check=False,
        )
        missing = [line.split()[0] for line in result.stdout.splitlines() if "not found" in line]
        if result.returncode != 0 or missing:
            raise RunError(
                f"{self.executable} cannot start: libraries not found {missing or result.stderr.strip()}; "
                f"re-run `make cfdem` (or `solvers/cfdem/build.sh {self.executable.parents[1]}`)"
            )


def find_solver(prefix: Path | None = None) -> CfdemSolver | None:
    """The built solver in `prefix` (default `default_prefix`), else cfdemSolverPiso on PATH, else None.

    A prefix holding a solver but no stamp is an unfinished build: RunError saying how to finish it.
    """
    prefix = prefix or default_prefix()
    executable = prefix / "bin" / SOLVER
    if executable.exists():
        if not (prefix / STAMP).exists():
            raise RunError(
                f"{prefix}: an unfinished CFDEMcoupling build ({STAMP} missing): run `make cfdem` again to finish it"
            )
        return CfdemSolver(executable, prefix / "lib", prefix / "src" / "CFDEMcoupling-PUBLIC")
    on_path = shutil.which(SOLVER)
    return CfdemSolver(Path(on_path)) if on_path else None
