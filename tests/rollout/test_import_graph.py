"""pantry/rollout's modules import one another one way: no circle, lazy or for type checks."""

from __future__ import annotations

import ast
import graphlib
from pathlib import Path

ROLLOUT = Path(__file__).resolve().parents[2] / "pantry" / "rollout"


def imports(path: Path) -> set[str]:
    """Every pantry.rollout module `path` imports anywhere (inside functions and TYPE_CHECKING too)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            if node.module == "pantry.rollout":
                found |= {f"pantry.rollout.{a.name}" for a in node.names}
            elif node.module.startswith("pantry.rollout."):
                found.add(node.module)
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("pantry.rollout.")}
    return found


def test_no_module_of_rollout_imports_one_that_imports_it_back() -> None:
    graph = {f"pantry.rollout.{p.stem}": imports(p) for p in ROLLOUT.glob("*.py") if p.stem != "__init__"}
    order = list(graphlib.TopologicalSorter(graph).static_order())  # CycleError names a circle
    assert order.index("pantry.rollout.policies") < order.index("pantry.rollout.verified")
    assert order.index("pantry.rollout.results") < order.index("pantry.rollout.outputs")
