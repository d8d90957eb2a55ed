"""The robot's belief over a stack whose carrier's top is hidden by the box it carries.

Two tomato soup cans (66 x 66 x 101 mm), one exactly on the other, both at their goals, in the
table's front right corner: the camera (in front of the table, at x = 0.4) sees the lower can's
front and left sides up to the seam and none of its top. Its "top face" used to be the upper
band of those two sides, 14 mm low and 3.5 mm off in y; the belief took that for a move off the
goal, and the expert then labelled the upper can `intermediate` (it rests on an object that must
move), put it back once the lower one was seen again, and so on: the loop of rollout scene 20.
"""

from __future__ import annotations

import numpy as np
import pytest

from pantry import keys
from pantry.cli.app import compose_config, to_schema
from pantry.expert import label_state
from pantry.rollout import sim_world
from pantry.rollout.sim_world import SimWorld
from pantry.sim.perception import Estimate
from pantry.world import Scene, Table

CAN = [0.066, 0.066, 0.101]
PUDDING = [0.035, 0.110, 0.089]


def corner_stack() -> Scene:
    """The two cans at their goals, and a pudding box that still has to move (so not solved)."""
    sizes = np.array([CAN, CAN, PUDDING])
    pos = np.array([[0.7137, 0.0501, 0.0], [0.7137, 0.0501, 0.101], [0.3, 0.3, 0.0]])
    goal = pos.copy()
    goal[2, :2] = [0.3, 0.45]
    return Scene(["can", "can", "pudding"], sizes, pos, goal, Table(gripper_clearance=0.05))


@pytest.fixture(scope="module")
def world():
    cfg = to_schema(compose_config("rollout", ["perception=camera", "executor=teleport", "world=sim"]))
    world = SimWorld(cfg)
    yield world
    world.close()


def test_the_hidden_carrier_keeps_its_goal_and_the_box_on_it_is_left_standing(world):
    scene = corner_stack()
    world.reset(scene, [0, 0, 0])
    belief = world.observe(scene)
    labels = label_state(belief)
    assert labels[1] == keys.LEAVE and labels[0] == keys.LEAVE  # the old belief: 1 intermediate
    assert np.isnan(world.last.perceived[0]).all()  # the lower can: reported missing
    np.testing.assert_array_equal(belief.pos[:2], scene.goal[:2])  # remembered, at its goal


def test_a_height_error_alone_does_not_move_a_box_off_its_goal(world, monkeypatch):
    # The old perception's reading of the hidden carrier: 14 mm low and 3.5 mm off in y. Put on
    # the table under it, the reading is within the 1 cm association of the goal.
    scene = corner_stack()
    world.reset(scene, [0, 0, 0])
    reading = scene.pos.copy()
    reading[0] += [-0.0013, -0.0035, -0.0142]

    def perceive(*_args, **_kwargs):
        seen = np.ones(3, dtype=bool)
        extent = scene.sizes[:, :2].copy()
        return Estimate(reading, seen, extent, np.full(3, 100), 0.0)

    monkeypatch.setattr(sim_world, "perceive", perceive)
    belief = world.observe(scene)
    np.testing.assert_array_equal(belief.pos, scene.pos)  # the cans at their goals, as they are
    assert label_state(belief)[1] == keys.LEAVE


@pytest.mark.parametrize("noise, moved", [(0.0, True), (0.005, False)])
def test_under_depth_noise_a_reading_12_mm_off_is_not_taken_for_a_move(noise, moved, monkeypatch):
    # Noise-free, a reading 12 mm off the belief is a move (the gate is 1 cm); at 0.5 % depth
    # noise the gate widens by twice a pixel's depth std at the box's range (1.5 m: 15 mm).
    overrides = ["perception=camera", "executor=teleport", "world=sim", f"sim.camera.depth_noise={noise}"]
    world = SimWorld(to_schema(compose_config("rollout", overrides)))
    try:
        scene = corner_stack()
        world.reset(scene, [0, 0, 0])
        reading = scene.pos.copy()
        reading[2, 1] -= 0.012

        def perceive(*_args, **_kwargs):
            return Estimate(reading, np.ones(3, dtype=bool), scene.sizes[:, :2].copy(), np.full(3, 100), 0.0)

        monkeypatch.setattr(sim_world, "perceive", perceive)
        belief = world.observe(scene)
        assert belief.pos[2, 1] == pytest.approx(scene.pos[2, 1] - 0.012 if moved else scene.pos[2, 1])
    finally:
        world.close()
