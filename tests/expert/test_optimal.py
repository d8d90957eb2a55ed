"""The optimal planner: never longer than the expert, never shorter than the objects to move,
and equal to a plain breadth-first search written here."""

from __future__ import annotations

import contextlib
from collections import deque

import numpy as np
import pytest

from pantry.expert import NoIntermediatePose, intermediate_pose, solve
from pantry.expert.optimal import optimal_length
from pantry.world import apply_move, sample_scene
from pantry.world.transition import IllegalMoveError
from tests.conftest import world_config

STEP = 0.02


def bfs_length(scene, limit: int = 12) -> int:
    """Breadth-first over the same action set: goal moves and both strategies' parking poses."""
    frontier, seen = deque([(scene, 0)]), {scene.pos.round(6).tobytes()}
    while frontier:
        state, depth = frontier.popleft()
        if state.solved():
            return depth
        assert depth < limit
        for i in range(state.n):
            dests = [state.goal[i]]
            for strategy in ("staging", "nearest_free"):
                with contextlib.suppress(NoIntermediatePose):
                    dests.append(intermediate_pose(state, i, strategy, STEP))
            for dest in dests:
                try:
                    after = apply_move(state, i, dest)
                except IllegalMoveError:
                    continue
                key = after.pos.round(6).tobytes()
                if key not in seen:
                    seen.add(key)
                    frontier.append((after, depth + 1))
    raise AssertionError("unsolvable")


def _scenes(n: int, count: int):
    world = world_config()
    k = 0
    while count:
        scene = sample_scene(np.random.default_rng([41, n, k]), n, world)
        k += 1
        try:
            expert = len(solve(scene, "staging", STEP))
        except NoIntermediatePose:
            continue
        count -= 1
        yield scene, expert


@pytest.mark.parametrize("n", [2, 3])
def test_optimal_equals_breadth_first_search(n: int) -> None:
    for scene, _ in _scenes(n, 4):
        assert optimal_length(scene, STEP) == bfs_length(scene)


@pytest.mark.parametrize("n", [4])
def test_optimal_is_between_the_objects_to_move_and_the_expert(n: int) -> None:
    for scene, expert in _scenes(n, 5):
        best = optimal_length(scene, STEP)
        assert best is not None
        assert int(np.count_nonzero(~scene.at_goal())) <= best <= expert
