"""Run: a case folder executed by a solver engine (liggghts, cfdem, builtin), with manifest and logs.

runner (engines, commands, progress, manifest, resume / force), solver_env
(the Debian solvers' environment and OpenFOAM utility calls).
"""

from cfdem_collapse.run.runner import RunError, run_case

__all__ = ["RunError", "run_case"]
