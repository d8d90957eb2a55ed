"""Recovery in the simulated loop: a failed move is seen, replanned and retried; impossible sim configs."""

from __future__ import annotations

import numpy as np
import pytest

from pantry import keys
from pantry.cli.app import compose_config, to_schema
from pantry.errors import PantryError
from pantry.expert import solve
from pantry.rollout.policy_choice import make_policy
from pantry.rollout.runner import run_episode
from pantry.sim.loop import SimWorld
from pantry.world import Scene, Table

POTTED_MEAT = [0.050, 0.097, 0.082]


def one_box_scene() -> Scene:
    start = np.array([[0.25, 0.3, 0.0]])
    goal = np.array([[0.55, 0.3, 0.0]])
    return Scene(["010_potted_meat_can"], np.array([POTTED_MEAT]), start, goal, Table(gripper_clearance=0.05))


def test_a_box_dropped_mid_move_is_detected_seen_again_and_moved_on_a_retry():
    # A gripper fault: a few steps into the first lift the fingers open (as if the motor let
    # go), and the box falls back about a centimetre. The finger joints tell the arm (dropped),
    # the camera finds the box where it fell, the expert plans the move again from that belief,
    # and the retry puts it at its goal: judged on the settled simulator, not on the belief.
    cfg = to_schema(compose_config("rollout", ["perception=camera", "executor=arm", "world=sim"]))
    scene = one_box_scene()
    world = SimWorld(cfg)
    try:
        arm, calls = world.arm, {"squeeze": 0, "moves": 0}
        drive, move = arm._drive, arm.move

        def faulty_drive(q, velocity=None, fingers=None):
            if fingers == 0.0 and calls["moves"] == 1:  # squeezing, in the first move only
                calls["squeeze"] += 1
                if calls["squeeze"] > 60:  # into the lift: let go
                    fingers = cfg.sim.finger_stroke
            return drive(q, velocity, fingers)

        def counted_move(*args, **kwargs):
            calls["moves"] += 1
            return move(*args, **kwargs)

        arm._drive, arm.move = faulty_drive, counted_move
        rng = np.random.default_rng(0)
        result = run_episode(
            0, scene, solve(scene, "staging", 0.01), make_policy("expert"), cfg, rng, None, world=world
        )
        stats = result.sim
        assert stats.move_failures[0] == keys.SIM_DROPPED
        assert stats.retries == len(stats.move_failures) >= 1
        assert calls["moves"] == 1 + stats.retries
        assert result.success and result.reason == "solved"  # the simulator's verdict
        assert np.abs(world.sim.poses()[0] - scene.goal[0]).max() < cfg.sim.goal_tol
        assert stats.failure == ""
    finally:
        world.close()


def test_retries_run_out_and_end_the_episode_with_the_cause():
    # Every grasp is let go at once: with sim.retries=1 the episode ends after two tries.
    cfg = to_schema(
        compose_config("rollout", ["perception=camera", "executor=arm", "world=sim", "sim.retries=1"])
    )
    world = SimWorld(cfg)
    try:
        drive = world.arm._drive
        world.arm._drive = lambda q, velocity=None, fingers=None: drive(
            q, velocity, cfg.sim.finger_stroke if fingers == 0.0 else fingers
        )
        scene = one_box_scene()
        rng = np.random.default_rng(0)
        result = run_episode(
            0, scene, solve(scene, "staging", 0.01), make_policy("expert"), cfg, rng, None, world=world
        )
        assert not result.success and result.reason == keys.OUTCOME_MOVE_FAILED
        assert result.sim.retries == 1 and len(result.sim.move_failures) == 2
        assert result.sim.failure == result.sim.move_failures[-1]
    finally:
        world.close()


@pytest.mark.parametrize(
    "override, message",
    [
        # The stock Franka opens 80 mm: the tuna can is 85 mm across either side.
        ("sim.finger_stroke=0.04", "too narrow for 007_tuna_fish_can"),
        # Friction 0.05 on the pads' 1.0: 4 N of grip for a cracker box of 7.8 N.
        ("sim.friction=0.05", "could not lift it"),
        ("sim.settle_steps=0", "sim.settle_steps must be >= 1"),
        ("sim.retries=-1", "sim.retries must be >= 0"),
        ("sim.time_budget=0", "sim.time_budget must be > 0"),
        ("sim.time_budget=-5", "sim.time_budget must be > 0"),
    ],
)
def test_impossible_arm_configs_are_one_line_errors(override, message):
    with pytest.raises(PantryError, match=message) as err:
        to_schema(compose_config("rollout", ["executor=arm", override]))
    assert "\n" not in str(err.value)
