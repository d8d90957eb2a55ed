"""The expert solving many episodes at once: one labelling per state, for a whole batch.

Every round labels the current state of every unfinished episode in one call
(arrays (B, n, ...)), picks each episode's move from those labels, finds the
intermediate poses the batch needs (the first chunk of the staging scan for all
of them together), and applies the moves. The labels that choose a move also
make it legal (a `target` move is legal by definition, an intermediate pose is
checked by the scan), so moves are not validated again unless `checked=True`,
which tests use to hold the rules to the world's own `move_violation`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pantry.expert.intermediate import NoIntermediatePose, intermediate_pose, staging_poses
from pantry.expert.labels import analyse_arrays
from pantry.expert.near_labels import NearAnalysis, analyse_near
from pantry.keys import INTERMEDIATE, TARGET
from pantry.world.geometry import GOAL_TOL, all_last, box_corners
from pantry.world.scene import Scene, Table
from pantry.world.transition import IllegalMoveError, move_violation

# From this many objects the labels come from the pairs near each other (`near_labels`);
# below, nearly every pair is near and the all-pairs arrays cost less (same labels either way).
NEAR_FROM = 12


@dataclass
class Episodes:
    """The states of S episodes, sorted by (scene, step); dropped scenes hold no states."""

    scene: np.ndarray  # (T,) which scene each state belongs to
    step: np.ndarray  # (T,) index of the state in its episode
    pos: np.ndarray  # (T, n, 3) poses before the move
    labels: np.ndarray  # (T, n) int8
    node: np.ndarray  # (T,) the object moved
    kind: np.ndarray  # (T,) TARGET or INTERMEDIATE
    dest: np.ndarray  # (T, 3) where it goes
    lengths: np.ndarray  # (S,) states per episode (0 for a dropped scene)
    dropped: np.ndarray  # (S,) no intermediate pose was found somewhere in the episode


def solve_batch(
    sizes: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    table: Table,
    strategy: str = "staging",
    grid_step: float = 0.01,
    checked: bool = False,
) -> Episodes:
    """The expert's episodes from S start states (S, n, 3) to their goals, solved side by side.

    Every object moves at most twice, so an episode longer than 2n steps is a bug
    and raises; so does an unsolved state with no `target` or `intermediate` object.
    """
    n_scenes, n = start.shape[:2]
    goal_lo, goal_hi = box_corners(goal, sizes)  # fixed for an episode: computed once
    pos = start.copy()
    dropped = np.zeros(n_scenes, dtype=bool)
    active = np.arange(n_scenes)
    rounds: list[tuple[np.ndarray, ...]] = []
    analyse = analyse_near if n >= NEAR_FROM else analyse_arrays
    for step in range(2 * n + 1):
        # solved episodes leave first: labelling their last state would decide nothing
        unsolved = ~all_last(np.abs(pos[active] - goal[active]) <= GOAL_TOL).all(axis=1)
        active = active[unsolved]
        if not len(active):
            break
        if step == 2 * n:
            raise RuntimeError(f"expert exceeded 2n = {2 * n} steps: this is a bug")
        lo, hi = box_corners(pos[active], sizes[active])
        facts = analyse(pos[active], goal[active], lo, hi, goal_lo[active], goal_hi[active], table)
        labels, is_open = facts.labels, facts.open
        node, kind = choose_nodes(labels, goal[active, :, 2], pos[active, :, 2])
        dest = goal[active, node].copy()
        parked = np.flatnonzero(kind == INTERMEDIATE)
        if len(parked):
            terms = facts.scene_terms(parked, node[parked]) if isinstance(facts, NearAnalysis) else None
            found = _park(
                parked,
                active,
                node,
                dest,
                lo,
                hi,
                goal_lo,
                goal_hi,
                is_open,
                sizes,
                pos,
                goal,
                table,
                strategy,
                grid_step,
                terms,
            )
            lost = parked[~found]
            if len(lost):
                dropped[active[lost]] = True
                keep = np.setdiff1d(np.arange(len(active)), lost)
                active, labels, node, kind, dest = (
                    active[keep],
                    labels[keep],
                    node[keep],
                    kind[keep],
                    dest[keep],
                )
        if checked:
            _check_moves(active, node, dest, sizes, pos, goal, table)
        rounds.append((active, np.full(len(active), step), pos[active], labels, node, kind, dest))
        pos[active, node] = dest
    if not rounds:  # every scene started solved
        empty = np.zeros(0, dtype=np.int64)
        rounds = [
            (
                empty,
                empty,
                np.zeros((0, n, 3)),
                np.zeros((0, n), np.int8),
                empty,
                empty.astype(np.int8),
                np.zeros((0, 3)),
            )
        ]
    scene, steps, poses, labels, node, kind, dest = (np.concatenate(column) for column in zip(*rounds))
    keep = ~dropped[scene]
    order = np.flatnonzero(keep)[np.lexsort((steps[keep], scene[keep]))]
    lengths = np.bincount(scene[keep], minlength=n_scenes)
    return Episodes(
        scene[order],
        steps[order],
        poses[order],
        labels[order],
        node[order],
        kind[order],
        dest[order],
        lengths,
        dropped,
    )


def choose_nodes(labels: np.ndarray, goal_z: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(node, kind) per scene from labels (B, n): `choose_node`'s rule for a batch.

    A `target` with the lowest goal z goes first, else the `intermediate` object
    with the highest current z; `argmin`/`argmax` take the first, so ties go to
    the lowest index.
    """
    is_target = labels == TARGET
    is_parked = labels == INTERMEDIATE
    has_target = is_target.any(axis=1)
    stuck = ~has_target & ~is_parked.any(axis=1)
    if stuck.any():
        bad = labels[np.argmax(stuck)]
        raise RuntimeError(
            "expert found no target or intermediate object in an unsolved scene "
            f"(labels {bad.tolist()}): this is a bug in the labelling rules"
        )
    lowest_goal = np.argmin(np.where(is_target, goal_z, np.inf), axis=1)
    highest = np.argmax(np.where(is_parked, z, -np.inf), axis=1)
    node = np.where(has_target, lowest_goal, highest)
    kind = np.where(has_target, TARGET, INTERMEDIATE).astype(np.int8)
    return node, kind


def _park(
    parked,
    active,
    node,
    dest,
    lo,
    hi,
    goal_lo,
    goal_hi,
    is_open,
    sizes,
    pos,
    goal,
    table,
    strategy,
    step,
    terms=None,
):
    """Fill `dest` for the episodes `parked` (rows of `active`); returns which found a pose.
    `terms`: the staging scan's `scene_terms` of the parked rows, when the labelling has them."""
    found = np.zeros(len(parked), dtype=bool)
    scenes = active[parked]
    if strategy == "staging":
        poses, found = staging_poses(
            lo[parked],
            hi[parked],
            goal_lo[scenes],
            goal_hi[scenes],
            is_open[parked],
            sizes[scenes],
            node[parked],
            table,
            step,
            terms,
        )
        dest[parked[found]] = poses[found]
        return found
    for k in range(len(parked)):  # `nearest_free`: one scene at a time
        row, s = parked[k], active[parked[k]]
        scene = Scene([""] * sizes.shape[1], sizes[s], pos[s], goal[s], table)
        try:
            dest[row] = intermediate_pose(scene, int(node[row]), strategy, step)
            found[k] = True
        except NoIntermediatePose:
            pass
    return found


def _check_moves(active, node, dest, sizes, pos, goal, table) -> None:
    for row, s in enumerate(active):
        scene = Scene([""] * sizes.shape[1], sizes[s], pos[s], goal[s], table)
        reason = move_violation(scene, int(node[row]), dest[row])
        if reason is not None:
            raise IllegalMoveError(f"the expert chose an illegal move of object {node[row]}: {reason}")
