"""The shortest plan of a small scene: A* over moves, with the world's transition function.

How good is the expert? Its rules solve every scene in at most 2n moves, but they may park
an object that a cleverer order would never have touched. This search finds the fewest
moves over a discretised action set: in every state, each free object may go to its goal
or to one of the intermediate poses the expert's strategies would give it there (the
staging-strip scan and the nearest free pose), every move checked by `apply_move`. The
heuristic, the number of objects not at their goal, never overestimates (each needs a
move), so the first solved state popped is a shortest plan over that action set. Meant for
n <= 6; `max_expansions` bounds the work.
"""

from __future__ import annotations

import heapq
import itertools

import numpy as np

from pantry.expert.intermediate import NoIntermediatePose, intermediate_pose
from pantry.world.scene import Scene
from pantry.world.transition import IllegalMoveError, apply_move

STRATEGIES = ("staging", "nearest_free")
KEY_DECIMALS = 6  # poses equal to a micrometre are one state (the goal tolerance)


def _key(pos: np.ndarray) -> bytes:
    return np.round(pos, KEY_DECIMALS).tobytes()


def _moves(scene: Scene, grid_step: float) -> list[tuple[int, np.ndarray]]:
    """(object, destination) of every move the action set offers in `scene`, legal or not."""
    at_goal = scene.at_goal()
    free = scene.free()
    moves = []
    for i in range(scene.n):
        if not free[i]:
            continue
        if not at_goal[i]:
            moves.append((i, scene.goal[i]))
        seen = set()
        for strategy in STRATEGIES:
            try:
                pose = intermediate_pose(scene, i, strategy, grid_step)
            except NoIntermediatePose:
                continue
            if pose.tobytes() not in seen:
                seen.add(pose.tobytes())
                moves.append((i, pose))
    return moves


def optimal_length(scene: Scene, grid_step: float = 0.01, max_expansions: int = 20000) -> int | None:
    """Fewest moves that solve `scene` over the action set above; None past `max_expansions`."""
    start = scene.copy()
    if start.solved():
        return 0
    counter = itertools.count()  # ties: first pushed first, so the search is deterministic
    h0 = int(np.count_nonzero(~start.at_goal()))
    frontier = [(h0, 0, next(counter), start)]
    best = {_key(start.pos): 0}
    expansions = 0
    while frontier:
        _, g, _, state = heapq.heappop(frontier)
        if state.solved():
            return g
        if best.get(_key(state.pos), g) < g:
            continue  # reached more cheaply since it was pushed
        expansions += 1
        if expansions > max_expansions:
            return None
        for i, dest in _moves(state, grid_step):
            try:
                after = apply_move(state, i, dest)
            except IllegalMoveError:
                continue
            key = _key(after.pos)
            if best.get(key, g + 2) <= g + 1:
                continue
            best[key] = g + 1
            h = int(np.count_nonzero(~after.at_goal()))
            heapq.heappush(frontier, (g + 1 + h, g + 1, next(counter), after))
    return None
