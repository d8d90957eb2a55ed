"""pantry.sim: the world in a physics simulator (PyBullet): scene, camera, perception, arm, verdict.

    perception=camera executor=arm   (pantry rollout) runs camera -> perception -> policy -> arm

Downstream of `world` and `expert`; the rollout runner calls it through
`pantry.rollout.sim_world`, so nothing here knows about logging or policies. Modules:
scene (bodies), camera (depth, segmentation, colour), perception (poses and identities
from the images and the catalog), belief (the planner's reading of measurements), goal
(the settled simulator's verdict), stability, panda and arm.
"""

import os as _os
import sys as _sys


def _import_quietly() -> None:
    """Import pybullet with its build-time banner (printed on stderr by the C module) muted:
    a stage's stderr carries pantry's one-line errors and nothing else."""
    if "pybullet" in _sys.modules:
        return
    _sys.stderr.flush()
    saved = _os.dup(2)
    try:
        with open(_os.devnull, "w") as null:
            _os.dup2(null.fileno(), 2)
            import pybullet  # noqa: F401
    finally:
        _os.dup2(saved, 2)
        _os.close(saved)


_import_quietly()
