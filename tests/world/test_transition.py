"""The transition function applies legal moves and names the condition an illegal one breaks."""

from __future__ import annotations

import numpy as np
import pytest

from pantry.world import IllegalMoveError, Scene, Table, apply_move, move_violation

CUBE = [0.05, 0.05, 0.05]


def scene(pos, goal=None) -> Scene:
    n = len(pos)
    return Scene(["cube"] * n, [CUBE] * n, pos, goal if goal is not None else pos, Table())


def test_legal_move_changes_only_that_object() -> None:
    s = scene([[0.1, 0.1, 0], [0.3, 0.3, 0]])
    after = apply_move(s, 0, np.array([0.5, 0.2, 0.0]))
    np.testing.assert_array_equal(after.pos[0], [0.5, 0.2, 0.0])
    np.testing.assert_array_equal(after.pos[1], s.pos[1])
    np.testing.assert_array_equal(s.pos[0], [0.1, 0.1, 0])  # the input state is untouched


@pytest.mark.parametrize(
    ("pos", "i", "pose", "reason"),
    [
        ([[0.1, 0.1, 0], [0.1, 0.1, 0.05]], 0, [0.5, 0.5, 0], "not free: object 1 rests on it"),
        ([[0.1, 0.1, 0], [0.3, 0.3, 0]], 0, [0.31, 0.3, 0], "would intersect object 1"),
        ([[0.1, 0.1, 0], [0.3, 0.3, 0]], 0, [0.79, 0.3, 0], "not be inside the table"),
        ([[0.1, 0.1, 0], [0.3, 0.3, 0]], 0, [0.5, 0.5, 0.02], "would not rest on exactly one object"),
        ([[0.1, 0.1, 0], [0.3, 0.3, 0]], 0, [0.5, 0.5, 0.05], "would not rest on exactly one object"),
        ([[0.1, 0.1, 0], [0.3, 0.3, 0]], 5, [0.5, 0.5, 0], "does not exist"),
    ],
)
def test_illegal_moves_are_refused_with_reason(pos, i, pose, reason) -> None:
    s = scene(pos)
    assert reason in move_violation(s, i, np.array(pose, dtype=float))
    with pytest.raises(IllegalMoveError, match=reason):
        apply_move(s, i, np.array(pose, dtype=float))


def test_surrounded_object_cannot_move() -> None:
    centre = [0.4, 0.3, 0]
    ring = [[0.4 + dx, 0.3 + dy, 0] for dx, dy in [(0.06, 0), (-0.06, 0), (0, 0.06), (0, -0.06)]]
    s = scene([centre, *ring])
    assert s.surrounded()[0] and not s.free()[0]
    assert "surrounded" in move_violation(s, 0, np.array([0.1, 0.1, 0.0]))
    # with one neighbour gone beyond gripper clearance the centre is free again
    s.pos[1, 0] = 0.4 + 0.05 + 0.031
    assert not s.surrounded()[0]


def test_stacking_on_top_and_staging_strip_are_legal() -> None:
    s = scene([[0.1, 0.1, 0], [0.3, 0.3, 0]])
    assert move_violation(s, 0, np.array([0.3, 0.3, 0.05])) is None  # on top of object 1
    assert move_violation(s, 0, np.array([0.3, 0.3 + 0.024, 0.05])) is None  # centre just inside
    assert move_violation(s, 0, np.array([0.3, 0.3 + 0.026, 0.05])) is not None  # centre off the top
    assert move_violation(s, 0, np.array([0.4, 0.8, 0.0])) is None  # staging strip
