"""At goal means every coordinate within 1e-6 of the goal pose (DESIGN.md section 2), by hand."""

from __future__ import annotations

import pytest

from pantry.world import Scene, Table


@pytest.mark.parametrize(
    ("offset", "at_goal"),
    [
        ((0.0, 0.0, 0.0), True),
        ((5e-7, -5e-7, 0.0), True),
        ((2e-6, 0.0, 0.0), False),
        ((0.0, 0.0, 5e-4), False),
        ((0.0, -1e-4, 0.0), False),
    ],
)
def test_at_goal_tolerance(offset, at_goal: bool) -> None:
    goal = [0.3, 0.3, 0.0]
    pos = [g + d for g, d in zip(goal, offset)]
    scene = Scene(["cube"], [[0.05, 0.05, 0.05]], [pos], [goal], Table())
    assert scene.at_goal().tolist() == [at_goal]
    assert scene.solved() is at_goal
