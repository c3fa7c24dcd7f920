"""When the linear solves of a step stop: the case's system/fvSolution, applied as OpenFOAM applies it.

OpenFOAM normalises a solver's residual (lduMatrix::solver::normFactor, solverPerformance::checkConvergence,
OpenFOAM-6 src/OpenFOAM/matrices/lduMatrix):

    normFactor = sum |A x0 - A xbar| + sum |b - A xbar| + 1e-20,   xbar = mean(x0), x0 the initial guess
    residual   = sum |b - A x| / normFactor

and stops once residual < tolerance, or residual < relTol x (the initial residual) when relTol > 0.
cfdemSolverPiso solves p with the `p` controls in every corrector but the last, which takes `pFinal`
(p.select(piso.finalInnerIter())), and each velocity component with `U`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

from foamlib import FoamFile

__all__ = ["Convergence", "SolverControls", "TIGHT", "from_fv_solution"]


@dataclass(frozen=True)
class Convergence:
    """OpenFOAM's `tolerance` and `relTol` of one solver entry."""

    tolerance: float
    rel_tol: float = 0.0


@dataclass(frozen=True)
class SolverControls:
    """The solver entries a PISO step uses, and its number of pressure correctors."""

    p: Convergence
    p_final: Convergence
    u: Convergence
    n_correctors: int = 2

    def pressure(self, corrector: int) -> Convergence:
        """The controls of pressure corrector `corrector` (0-based): pFinal for the last one."""
        return self.p_final if corrector == self.n_correctors - 1 else self.p


#: Tight solves (residuals some decades above round-off) for the verification tests, which compare with
#: analytic solutions and with a second solver to 1e-8; 2 correctors (pimpleFoam's default).
TIGHT = SolverControls(p=Convergence(1e-11), p_final=Convergence(1e-11), u=Convergence(1e-13))


def _entry(solvers: dict[str, Any], name: str) -> dict[str, Any]:
    """A solvers{} entry with its `$other;` includes expanded (foamlib keeps them as keys without a value)."""
    entry: dict[str, Any] = {}
    for key, value in solvers[name].items():
        if key.startswith("$") and value is None:
            entry.update(_entry(solvers, key[1:]))
        else:
            entry[key] = value
    return entry


def _convergence(solvers: dict[str, Any], name: str) -> Convergence:
    entry = _entry(solvers, name)
    return Convergence(float(entry["tolerance"]), float(entry.get("relTol", 0.0)))


def from_fv_solution(path: Path) -> SolverControls:
    """The controls of a case's system/fvSolution (solvers p, pFinal, U; PISO nCorrectors)."""
    data = cast(dict[str, Any], FoamFile(path).as_dict())
    solvers = data["solvers"]
    return SolverControls(
        p=_convergence(solvers, "p"),
        p_final=_convergence(solvers, "pFinal"),
        u=_convergence(solvers, "U"),
        n_correctors=int(data["PISO"]["nCorrectors"]),
    )
