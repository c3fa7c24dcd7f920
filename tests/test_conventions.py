"""The package's calling convention: no call passes more than four positional arguments (options travel as
keywords or option objects), except where the callee's parameters are positional by nature: the numba kernels
(compiled with positional signatures), LIGGGHTS' C API, the C arrays of AtomViews, a function forwarding *args
(run_isolated) and rich's table rows."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "cfdem_collapse"
#: Modules of numba kernels: their calls to one another are positional.
KERNEL_MODULES = {"kernels.py", "pressure.py", "models.py", "exchange.py", "stages.py", "cell_fields.py"}
#: Callees whose arguments are positional by nature (by the source text of the called expression).
POSITIONAL_CALLEES = (
    "kernels.",
    "stages.momentum_predictor",
    "stages.pressure_operator",
    "stages.correctors",
    "cell_fields.",
    "self._lib.",
    "AtomViews",
    "run_isolated",
    "table.add_row",
)
MAX_POSITIONAL = 4


def test_no_call_passes_more_than_four_positional_arguments() -> None:
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path.name in KERNEL_MODULES:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.Call):
                continue
            positional = sum(not isinstance(a, ast.Starred) for a in node.args)
            callee = ast.unparse(node.func)
            if positional > MAX_POSITIONAL and not callee.startswith(POSITIONAL_CALLEES):
                found.append(f"{path.relative_to(PACKAGE)}:{node.lineno} {callee} ({positional})")
    assert not found, "calls with more than four positional arguments:\n" + "\n".join(found)
