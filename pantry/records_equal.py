"""Field-by-field equality for dataclass records that hold numpy arrays.

A dataclass's generated `__eq__` compares its fields as a tuple, and an array field
then raises (the truth value of an array is ambiguous). Records of the rollout log
(pantry.rollout.records) and of the simulated loop (pantry.sim.loop_log) both use this
one: equal when of one type and every field is equal, arrays by dtype and elements.
It sits at the bottom of the import order so that both may use it.
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np


def records_equal(a: object, b: object) -> bool:
    """Whether `a` and `b` are dataclasses of one type with equal fields (arrays element-wise)."""
    if type(a) is not type(b):
        return False
    for f in fields(a):  # type: ignore[arg-type]
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            if not (isinstance(x, np.ndarray) and isinstance(y, np.ndarray)):
                return False
            if x.dtype != y.dtype or not np.array_equal(x, y):
                return False
        elif x != y:
            return False
    return True
