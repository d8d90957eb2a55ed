"""Hand-built scenes, one for each labelling rule, with the expected labels written out."""

from __future__ import annotations

import numpy as np

from pantry.expert import analyse, choose_node, expert_move
from pantry.keys import INTERMEDIATE, LEAVE, TARGET
from pantry.world import Scene, Table

C = 0.05  # cube edge
T, L, I = TARGET, LEAVE, INTERMEDIATE  # noqa: E741  (the labels read as a row)


def cubes(pos, goal) -> Scene:
    return Scene(["cube"] * len(pos), [[C, C, C]] * len(pos), pos, goal, Table())


def test_object_under_another_is_left_and_the_top_moves() -> None:
    s = cubes(pos=[[0.2, 0.2, 0], [0.2, 0.2, C]], goal=[[0.6, 0.2, 0], [0.6, 0.45, 0]])
    assert analyse(s).labels.tolist() == [L, T]
    assert choose_node(s, analyse(s).labels) == (1, TARGET)


def test_object_at_goal_on_an_object_that_must_move_is_parked() -> None:
    # B is at its goal but stands on A, which is not at its goal: B has to make way.
    s = cubes(pos=[[0.2, 0.2, 0], [0.2, 0.2, C]], goal=[[0.6, 0.2, 0], [0.2, 0.2, C]])
    a = analyse(s)
    assert a.labels.tolist() == [L, I]
    assert a.must_move.tolist() == [True, True]


def test_object_on_someone_elses_goal_is_parked_at_the_far_end() -> None:
    # B stands (at its own goal) where A's goal is: B blocks, A must wait.
    s = cubes(pos=[[0.2, 0.2, 0], [0.5, 0.2, 0]], goal=[[0.52, 0.2, 0], [0.5, 0.2, 0]])
    a = analyse(s)
    assert a.labels.tolist() == [L, I]
    move = expert_move(s, a.labels, "staging")
    assert (move.node, move.kind) == (1, INTERMEDIATE)
    assert move.dest[2] == 0 and move.dest[1] - C / 2 >= 0.6  # on the staging strip
    near = expert_move(s, a.labels, "nearest_free")
    assert near.dest[1] + C / 2 <= 0.6  # nearest_free parks it in the work area, close by
    assert np.linalg.norm(near.dest[:2] - s.pos[1, :2]) < np.linalg.norm(move.dest[:2] - s.pos[1, :2])


def test_goal_above_an_object_that_must_still_move_waits() -> None:
    # B's goal is on top of A's current pose, but A itself still has to go.
    s = cubes(pos=[[0.2, 0.2, 0], [0.4, 0.4, 0]], goal=[[0.6, 0.2, 0], [0.2, 0.2, C]])
    assert analyse(s).labels.tolist() == [T, L]
    # once A is at its goal and B's goal is above A, B may go
    s2 = cubes(pos=[[0.6, 0.2, 0], [0.4, 0.4, 0]], goal=[[0.6, 0.2, 0], [0.6, 0.2, C]])
    assert analyse(s2).labels.tolist() == [L, T]


def test_placement_that_would_surround_an_object_is_deferred() -> None:
    # M (open) has neighbours on three sides; K's goal closes the fourth side.
    gap = 0.01
    m = [0.4, 0.3, 0]
    sides = [[0.4 + C + gap, 0.3, 0], [0.4 - C - gap, 0.3, 0], [0.4, 0.3 + C + gap, 0]]
    k_goal = [0.4, 0.3 - C - gap, 0]
    pos = [m, [0.1, 0.1, 0], *sides]
    goal = [[0.7, 0.5, 0], k_goal, *sides]
    a = analyse(cubes(pos, goal))
    assert a.surrounds[1].tolist() == [True, False, False, False, False]
    assert a.labels.tolist() == [T, L, L, L, L]  # M goes first; K must not wall it in
    assert a.blocks[0]


def test_surrounded_candidate_is_intermediate_when_its_own_goal_is_taken() -> None:
    gap = 0.01
    m = [0.4, 0.3, 0]
    sides = [[0.4 + C + gap, 0.3, 0], [0.4 - C - gap, 0.3, 0], [0.4, 0.3 + C + gap, 0]]
    # M's goal is occupied by X (at its goal), so M cannot go there: it has to be parked.
    pos = [m, [0.1, 0.1, 0], *sides, [0.7, 0.5, 0]]
    goal = [[0.7, 0.5, 0], [0.4, 0.3 - C - gap, 0], *sides, [0.7, 0.5, 0]]
    a = analyse(cubes(pos, goal))
    assert a.labels.tolist() == [I, L, L, L, L, I]


def test_solved_scene_is_all_leave() -> None:
    s = cubes(pos=[[0.2, 0.2, 0]], goal=[[0.2, 0.2, 0]])
    assert analyse(s).labels.tolist() == [L]
