"""The simulator holds a pantry scene where pantry says it stands."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pantry.sim.scene import SimScene
from pantry.sim.stability import stands, support_margins
from pantry.world import Scene, Table, sample_scene

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def stacked_scenes(world, n: int, count: int) -> list[Scene]:
    """Sampled scenes with at least one stack that stand physically (1 cm centre-of-mass margin)."""
    out, k = [], 0
    while len(out) < count:
        scene = sample_scene(np.random.default_rng([7, k]), n, world)
        k += 1
        if (scene.pos[:, 2] > 0).any() and stands(scene.pos, scene.sizes, 0.01):
            out.append(scene)
    return out


def test_sampled_stacks_settle_within_a_millimetre(rollout_cfg):
    # Two levels: three-level towers (up to 0.4 m on a 3 cm post) sway by up to 2 mm at the
    # default time step before they come to rest, which the rollout's 1 cm place_tol absorbs.
    world = replace(rollout_cfg.world, p_stack=0.6, max_levels=2)
    with SimScene(rollout_cfg.sim) as sim:
        for scene in stacked_scenes(world, 6, 6):
            sim.load(scene)
            np.testing.assert_allclose(sim.poses(), scene.pos, atol=1e-9)  # read back as loaded
            sim.settle()
            assert np.abs(sim.poses() - scene.pos).max() <= 1e-3
            assert sim.tilts().max() < 0.01


def test_body_ids_map_to_object_indices(rollout_cfg):
    scene = sample_scene(np.random.default_rng(0), 4, rollout_cfg.world)
    with SimScene(rollout_cfg.sim) as sim:
        sim.load(scene)
        assert [sim.object_of[b] for b in sim.body_ids] == [0, 1, 2, 3]
        assert set(sim.object_of).isdisjoint(sim.table_ids)


def tower(offset: float) -> Scene:
    """A 10 cm cube on a 4 cm wide post, its centre `offset` from the post's axis (x)."""
    sizes = np.array([[0.04, 0.04, 0.1], [0.1, 0.1, 0.1]])
    pos = np.array([[0.3, 0.3, 0.0], [0.3 + offset, 0.3, 0.1]])
    return Scene(["post", "cube"], sizes, pos, pos.copy(), Table())


def test_support_margin_is_the_centre_of_mass_distance_to_the_carrier_edge():
    # hand-derived: the cube's centre is 0.015 from the post's axis, the post's half-width 0.02
    margins = support_margins(tower(0.015).pos, tower(0.015).sizes)
    assert margins == [(pytest.approx(0.005), 1, 0)]


def test_three_level_stack_tips_when_the_pair_above_overhangs(rollout_cfg):
    # Each footprint centre lies inside its carrier's top (the world's rule), but the top two
    # boxes' common centre of mass lies beyond the bottom box's edge: physics tips them.
    sizes = np.array([[0.04, 0.1, 0.05], [0.1, 0.1, 0.02], [0.1, 0.1, 0.1]])
    pos = np.array([[0.3, 0.3, 0.0], [0.318, 0.3, 0.05], [0.36, 0.3, 0.07]])
    scene = Scene(["a", "b", "c"], sizes, pos, pos.copy(), Table())
    from pantry.world import configuration_violation

    assert configuration_violation(sizes, pos, scene.table) is None
    assert not stands(pos, sizes)
    with SimScene(rollout_cfg.sim) as sim:
        sim.load(scene)
        sim.settle(480)
        assert np.abs(sim.poses() - pos).max() > 0.01
