"""Sampled configurations are valid and leave nobody surrounded, for any seed, count and catalog."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pantry.errors import PantryError
from pantry.world import configuration_violation, sample_configuration, sample_scene, table_from_config
from pantry.world.geometry import TOL, box_corners, footprint_gap, rests_on
from tests.conftest import world_config


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 20), catalog=st.sampled_from(["ycb", "cubes"]))
def test_sampled_scenes_are_valid(seed: int, n: int, catalog: str) -> None:
    cfg = world_config(catalog)
    scene = sample_scene(np.random.default_rng(seed), n, cfg)
    table = table_from_config(cfg)
    assert scene.n == n and scene.pos.dtype == np.float64
    for poses in (scene.pos, scene.goal):
        assert configuration_violation(scene.sizes, poses, table) is None
        lo, hi = box_corners(poses, scene.sizes)
        # start and goal stay in the work area, never on the staging strip
        assert np.all(hi[:, 1] <= cfg.depth + TOL) and np.all(lo >= -TOL)
        probe = dataclasses.replace(scene, pos=poses)
        assert not probe.surrounded().any()
        # stacks respect max_levels
        on = rests_on(lo, hi)
        level = np.ones(n, dtype=int)
        for i in np.argsort(lo[:, 2], kind="stable"):
            if on[i].any():
                level[i] = level[on[i].argmax()] + 1
        assert level.max() <= cfg.max_levels
        # table objects keep min_gap between each other
        floor = np.flatnonzero(np.abs(poses[:, 2]) <= TOL)
        for a in floor:
            for b in floor:
                if a < b:
                    assert footprint_gap(lo[a], hi[a], lo[b], hi[b]) >= cfg.min_gap - 1e-9


def test_same_seed_same_scene() -> None:
    cfg = world_config()
    a = sample_scene(np.random.default_rng(7), 8, cfg)
    b = sample_scene(np.random.default_rng(7), 8, cfg)
    assert a.object_types == b.object_types
    np.testing.assert_array_equal(a.pos, b.pos)
    np.testing.assert_array_equal(a.goal, b.goal)


def test_stacking_happens_with_default_p_stack() -> None:
    cfg = world_config()
    rng = np.random.default_rng(0)
    stacked = sum(int((sample_scene(rng, 5, cfg).pos[:, 2] > 0).sum()) for _ in range(50))
    assert stacked > 20  # about a third of 250 objects try to stack; many succeed


def test_table_too_small_fails_with_clear_error() -> None:
    """It gives up after max_attempts tries per object (no timing: the error is the evidence)."""
    for attempts in (1, 200):
        cfg = world_config("ycb", "world.width=0.3", "world.depth=0.3", f"world.max_attempts={attempts}")
        with pytest.raises(PantryError, match="too small for 40 objects"):
            sample_configuration(np.random.default_rng(0), np.full((40, 3), 0.08), cfg)
