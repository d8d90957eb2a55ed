"""pybullet, imported with its build-time banner muted: `from pantry.sim.bullet import p`.

The C module prints "pybullet build time: ..." on stderr when it loads, and a stage's
stderr carries pantry's one-line errors and nothing else. Every module of pantry.sim that
talks to the physics imports pybullet through here; the loop's log and metrics modules do
not, so a plain rollout, which writes and reads the same log, never loads it.
"""

from __future__ import annotations

import os
import sys


def _import_quietly():
    if "pybullet" not in sys.modules:
        sys.stderr.flush()
        saved = os.dup(2)
        try:
            with open(os.devnull, "w") as null:
                os.dup2(null.fileno(), 2)
                import pybullet  # noqa: F401
        finally:
            os.dup2(saved, 2)
            os.close(saved)
    return sys.modules["pybullet"]


p = _import_quietly()
