"""The simulated loop's package imports one way, and a plain rollout never loads pybullet."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pantry.sim

SIM = Path(pantry.sim.__file__).parent
# pantry's stages after sim in the import order (world -> expert -> sim -> rollout -> ...).
LATER = ("dataset", "model", "train", "evaluate", "rollout", "replay", "report", "reproduce", "cli")


def imported(path: Path) -> set[str]:
    """Every module `path` imports anywhere (top level, in functions, under TYPE_CHECKING)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def test_sim_imports_nothing_later_in_the_order():
    modules = sorted(SIM.glob("*.py"))
    assert {m.stem for m in modules} >= {"loop", "loop_log", "loop_metrics", "arm", "perception"}
    upward = {
        (m.name, name)
        for m in modules
        for name in imported(m)
        if name.split(".")[0] == "pantry" and len(name.split(".")) > 1 and name.split(".")[1] in LATER
    }
    assert upward == set()


def test_physics_modules_import_pybullet_through_bullet_only():
    # a bare `import pybullet` prints the C module's banner on stderr
    bare = {m.name for m in SIM.glob("*.py") if m.name != "bullet.py" and "pybullet" in imported(m)}
    assert bare == set()


def run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)


def test_plain_rollout_modules_load_no_pybullet():
    code = (
        "import sys\n"
        "import pantry.rollout.logs.rollout_log, pantry.rollout.outputs, pantry.rollout.runner\n"
        "import pantry.sim.loop_log, pantry.sim.loop_metrics\n"
        "print('pybullet' in sys.modules)\n"
    )
    assert run(code).stdout.split() == ["False"]


def test_the_loop_loads_pybullet_without_its_banner():
    done = run("import sys, pantry.sim.loop\nprint('pybullet' in sys.modules)\n")
    assert done.stdout.split() == ["True"]
    assert done.stderr == ""
