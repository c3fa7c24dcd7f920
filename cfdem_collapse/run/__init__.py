"""Run: a case folder executed by a solver engine (liggghts, cfdem, builtin), with manifest and logs.

runner (run_case: state, lock, resume / force, the manifest's record of each command), engines (the
commands of each engine and where a resume starts), processes (one command: its log, CPU time, disk and
Ctrl-C), progress (simulated time from the logs, the bar, the ETA), manifest (manifest.json), lock
(run.lock), cfdem_build (finding the CFDEMcoupling build), solver_env (the Debian solvers' environment).
"""

from cfdem_collapse.run.runner import RunError, run_case

__all__ = ["RunError", "run_case"]
