"""pantry/rollout's modules import one another one way: no circle, lazy or for type checks; the
logging sub-package (logs/) never imports the planning modules around it."""

from __future__ import annotations

import ast
import graphlib
from pathlib import Path

ROLLOUT = Path(__file__).resolve().parents[2] / "pantry" / "rollout"


def module_name(path: Path) -> str:
    parts = path.relative_to(ROLLOUT).with_suffix("").parts
    return ".".join(["pantry", "rollout", *parts])


def imports(path: Path) -> set[str]:
    """Every pantry.rollout module `path` imports anywhere (inside functions and TYPE_CHECKING too)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("pantry.rollout"):
            package = ROLLOUT.joinpath(*node.module.split(".")[2:])
            if package.is_dir():  # `from pantry.rollout.logs import messages`: the modules named
                found |= {f"{node.module}.{a.name}" for a in node.names}
            else:
                found.add(node.module)
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("pantry.rollout.")}
    return found


def modules() -> dict[str, set[str]]:
    return {module_name(p): imports(p) for p in ROLLOUT.rglob("*.py") if p.stem != "__init__"}


def test_no_module_of_rollout_imports_one_that_imports_it_back() -> None:
    graph = modules()
    order = list(graphlib.TopologicalSorter(graph).static_order())  # CycleError names a circle
    assert order.index("pantry.rollout.policies") < order.index("pantry.rollout.verified")
    assert order.index("pantry.rollout.results") < order.index("pantry.rollout.outputs")
    assert "pantry.rollout.logs.rollout_log" in graph  # the sub-package is walked too


def test_the_logging_modules_import_no_planning_module() -> None:
    for name, imported in modules().items():
        if name.startswith("pantry.rollout.logs."):
            outside = {m for m in imported if not m.startswith("pantry.rollout.logs.")}
            assert outside <= {"pantry.rollout.records"}, f"{name} imports {outside}"
