"""The one-scene staging scan (`_qualifying_one`) against the batched conditions it restates."""

from __future__ import annotations

import numpy as np
import pytest

from pantry.expert import intermediate as I
from pantry.rollout.legal import LegalMoves
from pantry.world import apply_move, sample_scene
from tests.conftest import world_config


def _walk(n: int, seed: int, catalog: str, steps: int):
    """States of a random walk of legal moves (to the goal or parked) from a sampled scene."""
    state = sample_scene(np.random.default_rng(seed), n, world_config(catalog))
    legal, rng = LegalMoves(state), np.random.default_rng(seed + 1)
    for _ in range(steps):
        yield state
        moves = np.flatnonzero(legal.candidates(state.pos))
        if not len(moves):
            return
        node, column = divmod(int(rng.choice(moves)), 2)
        try:
            dest = state.goal[node] if column == 0 else I.intermediate_pose(state, node, "staging", 0.01)
        except I.NoIntermediatePose:
            return
        state = apply_move(state, node, dest)


@pytest.mark.parametrize(("n", "catalog"), [(1, "ycb"), (5, "cubes"), (9, "ycb"), (15, "ycb")])
def test_one_scene_scan_qualifies_exactly_the_poses_the_batch_does(n: int, catalog: str) -> None:
    compared = qualified = 0
    for seed in range(2):
        for state in _walk(n, seed, catalog, 4):
            lo, hi = state.corners()
            goal_lo, goal_hi = state.goal_corners()
            clearance = state.table.gripper_clearance
            for i in range(n):
                before, base = I._scan_terms(lo, hi, i, clearance)
                terms = I.scene_terms(lo[None], hi[None], np.array([i]), clearance)
                assert np.array_equal(before, terms[0][0]) and np.array_equal(base, terms[1][0])
                still_open = ~state.at_goal()
                still_open[i] = True
                others = np.arange(n) != i
                fixed = I._ScanTerms(lo, hi, goal_lo[:, :2], goal_hi[:, :2], still_open, others, before, base)
                for grid in (I.staging_grid(state, i, 0.01), I.table_grid(state, i, 0.01)[::17]):
                    want = I.qualifying(state, i, grid)  # qualifying_batch for this one scene
                    got = I._qualifying_one(fixed, state.sizes[i], grid, clearance)
                    assert np.array_equal(got, want), (seed, i)
                    compared += len(grid)
                    qualified += int(want.sum())
                first = I._first_qualifying(state, i, I.staging_grid(state, i, 0.01))
                staging = I.staging_grid(state, i, 0.01)
                ok = I.qualifying(state, i, staging)
                assert (first is None) == (not ok.any())
                if first is not None:
                    assert np.array_equal(first, [*staging[int(np.argmax(ok))], 0.0])
    assert 0 < qualified < compared  # both answers occur


@pytest.mark.parametrize(("n", "catalog"), [(5, "cubes"), (14, "ycb")])
def test_a_chunk_checked_against_the_objects_near_it_qualifies_the_same_poses(n: int, catalog: str) -> None:
    """`_near` drops the objects and goals out of a chunk's reach: over the chunks a scan
    checks (staging strip and nearest-first table grid, objects parked there by the walk),
    the answers must be the batched conditions' over every object."""
    compared = dropped = qualified = 0
    for seed in range(2):
        for state in list(_walk(n, seed, catalog, 12))[::3]:
            lo, hi = state.corners()
            goal_lo, goal_hi = state.goal_corners()
            clearance = state.table.gripper_clearance
            for i in range(0, n, 2):
                before, base = I._scan_terms(lo, hi, i, clearance)
                still_open = ~state.at_goal()
                still_open[i] = True
                others = np.arange(n) != i
                fixed = I._ScanTerms(lo, hi, goal_lo[:, :2], goal_hi[:, :2], still_open, others, before, base)
                table = I.table_grid(state, i, 0.01)
                nearest = table[np.argsort(np.linalg.norm(table - state.pos[i, :2], axis=1), kind="stable")]
                for grid in (I.staging_grid(state, i, 0.01), nearest[:320]):
                    want = I.qualifying(state, i, grid)
                    for start, width in ((0, 8), (8, 16), (24, 32), (56, 128), (184, 128), (312, 8)):
                        chunk = grid[start : start + width]
                        if not len(chunk):
                            continue
                        near = I._near(fixed, chunk, state.sizes[i, :2] * 0.5, clearance)
                        got = I._qualifying_one(near, state.sizes[i], chunk, clearance)
                        assert np.array_equal(got, want[start : start + width]), (seed, i, start)
                        compared += len(chunk)
                        qualified += int(got.sum())
                        dropped += len(lo) - len(near.lo)
    assert 0 < qualified < compared and dropped > 0  # both answers occur, and objects are left out
