"""The expert: choose the next move from the labels, and solve whole episodes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pantry.expert.batch import solve_batch
from pantry.expert.intermediate import NoIntermediatePose, intermediate_pose
from pantry.keys import INTERMEDIATE, TARGET
from pantry.world.scene import Scene


@dataclass(frozen=True)
class Move:
    """Move object `node` to `dest`; `kind` is TARGET (its goal) or INTERMEDIATE."""

    node: int
    kind: int
    dest: np.ndarray


@dataclass
class Step:
    """One sample of an episode: the state before the move, its labels and the move."""

    pos: np.ndarray  # (n, 3) poses before the move
    labels: np.ndarray  # (n,) int8
    move: Move


def choose_node(scene: Scene, labels: np.ndarray) -> tuple[int, int]:
    """(node, kind) of the expert's next move given the labels of `scene`.

    A `target` object goes first, the lowest goal first (so carriers are placed
    before what they carry); ties go to the lowest index. Otherwise the highest
    `intermediate` object moves (tops of stacks first).
    """
    return choose_from(scene.pos, scene.goal, labels)


def choose_from(pos: np.ndarray, goal: np.ndarray, labels: np.ndarray) -> tuple[int, int]:
    """choose_node on bare (n, 3) poses and goals: what a replay needs to mark the expert's move."""
    targets = np.flatnonzero(labels == TARGET)
    if len(targets):
        # lexsort sorts by the last key first: goal z, then index.
        return int(targets[np.lexsort((targets, goal[targets, 2]))[0]]), TARGET
    parked = np.flatnonzero(labels == INTERMEDIATE)
    if len(parked):
        return int(parked[np.lexsort((parked, -pos[parked, 2]))[0]]), INTERMEDIATE
    raise RuntimeError(
        "expert found no target or intermediate object in an unsolved scene "
        f"(labels {labels.tolist()}): this is a bug in the labelling rules"
    )


def expert_move(scene: Scene, labels: np.ndarray, strategy: str = "staging", grid_step: float = 0.01) -> Move:
    """The expert's next move in `scene`; raises NoIntermediatePose for a too-dense table."""
    node, kind = choose_node(scene, labels)
    if kind == TARGET:
        dest = scene.goal[node].copy()
    else:
        dest = intermediate_pose(scene, node, strategy, grid_step)
    return Move(node, kind, dest)


def solve(
    scene: Scene, strategy: str = "staging", grid_step: float = 0.01, checked: bool = False
) -> list[Step]:
    """The expert's whole episode from `scene` (not modified) until every object is at its goal.

    The one-scene case of `solve_batch`; raises NoIntermediatePose for a scene too
    dense to park in. `checked=True` validates every move with `move_violation`.
    """
    episodes = solve_batch(
        scene.sizes[None], scene.pos[None], scene.goal[None], scene.table, strategy, grid_step, checked
    )
    if episodes.dropped[0]:
        raise NoIntermediatePose("no intermediate pose on the table for an object of this scene")
    return [
        Step(
            episodes.pos[k],
            episodes.labels[k],
            Move(int(episodes.node[k]), int(episodes.kind[k]), episodes.dest[k]),
        )
        for k in range(len(episodes.scene))
    ]
