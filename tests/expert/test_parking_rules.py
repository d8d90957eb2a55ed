"""Intermediate poses keep clear of the parked object's own goal, even when it stands there now."""

from __future__ import annotations

import numpy as np
import pytest

from pantry.expert import analyse, expert_move
from pantry.keys import INTERMEDIATE, LEAVE
from pantry.world import Scene, Table
from tests import reference as ref

C = 0.05


@pytest.mark.parametrize("strategy", ["staging", "nearest_free"])
def test_object_parked_from_its_goal_keeps_clear_of_it(strategy: str) -> None:
    # B stands at its goal on A; A must go, so B is parked first (rule (c)).
    pos = [[0.2, 0.2, 0.0], [0.2, 0.2, C]]
    goal = [[0.6, 0.45, 0.0], [0.2, 0.2, C]]
    scene = Scene(["cube"] * 2, [[C, C, C]] * 2, pos, goal, Table())
    labels = analyse(scene).labels
    assert labels.tolist() == [LEAVE, INTERMEDIATE]
    move = expert_move(scene, labels, strategy)
    # hand-derived: B's goal footprint is [0.175, 0.225]^2; the pose must be 0.03 clear of it
    x, y, z = move.dest
    gap = max(abs(x - 0.2), abs(y - 0.2)) - C
    assert z == 0.0 and gap >= 0.03 - 1e-9
    state = ref.RefState.of(scene.sizes, scene.pos, scene.goal)
    np.testing.assert_allclose(move.dest, ref.intermediate_pose(state, 1, strategy), rtol=0, atol=1e-12)
