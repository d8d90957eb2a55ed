"""The robot's belief: measured, never copied from the simulator or the command, never snapped onto the goal."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pantry import keys
from pantry.cli.app import compose_config, to_schema
from pantry.expert import label_state
from pantry.sim.belief import plan_view
from pantry.sim.loop import SimWorld
from pantry.sim.perception import Detection, identify
from pantry.world import Scene, Table
from pantry.world.transition import configuration_violation

CAN = [0.066, 0.066, 0.101]
PUDDING = [0.035, 0.110, 0.089]


def corner_stack() -> Scene:
    """Two tomato soup cans, one exactly on the other at their goals in the table's front right
    corner (the lower can's top wholly hidden), and a pudding box that still has to move."""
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


def test_the_first_belief_comes_from_the_camera_and_finds_the_hidden_carrier(world):
    # The robot starts with nothing; the lower can's instance shows only its sides, its height says
    # it is a can, and it stands under the can on it: both read at their goals, left standing.
    scene = corner_stack()
    world.reset(scene, [0, 0, 0])
    assert np.isnan(world.belief).all()  # no copy of the true poses
    belief = world.observe(scene)
    assert not np.isnan(world.last.perceived).any()
    assert np.abs(world.belief - world.sim.poses()).max() < 4e-3
    np.testing.assert_array_equal(belief.pos[:2], scene.goal[:2])  # within accept_tol: at the goal
    labels = label_state(belief)
    assert labels[0] == labels[1] == keys.LEAVE


def test_after_a_move_the_belief_is_the_measurement_not_the_command(world, monkeypatch):
    # A sloppy placement: the box lands 3 cm from where it was sent. The belief follows the camera.
    scene = corner_stack()
    world.reset(scene, [0, 0, 0])
    state = world.observe(scene)
    set_pose = world.sim.set_pose
    monkeypatch.setattr(world.sim, "set_pose", lambda i, pose: set_pose(i, np.asarray(pose) + [0.03, 0, 0]))
    dest = scene.goal[2]
    assert world.execute(2, dest, 0.0) in ("", keys.SIM_SLIPPED)  # the per-move judge may see the slip
    monkeypatch.setattr(world.sim, "set_pose", set_pose)
    state.pos[2] = dest
    belief = world.observe(state)
    truth = world.sim.poses()[2]
    assert np.linalg.norm(world.belief[2] - truth) < 4e-3
    assert belief.pos[2, 0] == pytest.approx(truth[0], abs=4e-3)  # 3 cm off its goal: not at it
    assert not belief.at_goal()[2]


def test_nothing_is_snapped_onto_the_goal_beyond_accept_tol():
    # accept_tol 5 mm: a reading 4 mm off its goal is planned at it; 7 mm off stays the reading,
    # with or without depth noise (no noise gate). A height 14 mm low is put on its support.
    sizes = np.array([CAN, PUDDING])
    goal = np.array([[0.3, 0.3, 0.0], [0.6, 0.3, 0.0]])
    measured = goal + [[0.004, 0.0, 0.0], [0.0, 0.007, -0.0]]
    pos = plan_view(measured, sizes, goal, Table(), 0.005)
    np.testing.assert_array_equal(pos[0], goal[0])
    np.testing.assert_allclose(pos[1], measured[1])
    low = np.array([[0.3, 0.3, 0.0], [0.3, 0.3, CAN[2] - 0.014]])
    pos = plan_view(low, np.array([CAN, CAN]), low + [0.2, 0, 0], Table(), 0.005)
    assert pos[1, 2] == CAN[2]


def test_a_partly_hidden_reading_widens_acceptance_but_never_past_the_verdicts_tolerance():
    # 7 mm off with 3 mm it cannot tell (half a hidden part of its face): at the goal; 12 mm off
    # with 10 mm of doubt: the widening stops at goal_tol (1 cm), so it is not.
    sizes = np.array([CAN, PUDDING])
    goal = np.array([[0.3, 0.3, 0.0], [0.6, 0.3, 0.0]])
    measured = goal + [[0.007, 0.0, 0.0], [0.0, 0.012, 0.0]]
    pos = plan_view(measured, sizes, goal, Table(), 0.005, np.array([0.003, 0.010]), 0.01)
    np.testing.assert_array_equal(pos[0], goal[0])
    np.testing.assert_allclose(pos[1], measured[1])


def test_flush_neighbours_read_into_each_other_are_planned_touching():
    # Two boxes flush along x, measured 1.2 mm into each other: the one not at its goal gives way.
    sizes = np.array([PUDDING, PUDDING])
    goal = np.array([[0.2, 0.3, 0.0], [0.5, 0.5, 0.0]])
    measured = np.array([[0.2, 0.3, 0.0], [0.2 + 0.035 - 0.0012, 0.3, 0.0]])
    pos = plan_view(measured, sizes, goal, Table(), 0.005)
    assert configuration_violation(sizes, pos, Table()) is None
    np.testing.assert_array_equal(pos[0], goal[0])
    assert pos[1, 0] - pos[0, 0] == pytest.approx(0.035, abs=1e-6)


def _det(centre, top, extent, level=True) -> Detection:
    extent = np.asarray(extent, float)
    return Detection(
        np.asarray(centre, float),
        0.0,
        top,
        extent,
        -extent / 2,
        extent / 2,
        np.zeros((2, 2), bool),
        100,
        level,
    )


def test_identity_survives_two_boxes_of_one_size():
    # Two pudding boxes and a can. Without a prior the two boxes are interchangeable, but each gets
    # its own detection; with a prior each keeps its own, however close they stand.
    sizes = np.array([PUDDING, CAN, PUDDING])
    detections = [_det([0.30, 0.3], 0.089, [0.035, 0.11]), _det([0.34, 0.3], 0.089, [0.035, 0.11])]
    detections.append(_det([0.6, 0.5], 0.101, [0.066, 0.066]))
    blind = identify(detections, sizes, np.full((3, 3), np.nan))
    assert blind[1] == 2 and sorted([blind[0], blind[2]]) == [0, 1]
    prior = np.array([[0.345, 0.3, 0.0], [0.6, 0.5, 0.0], [0.295, 0.3, 0.0]])
    assert identify(detections, sizes, prior) == [1, 2, 0]
    prior[[0, 2]] = prior[[2, 0]]
    assert identify(detections, sizes, prior) == [0, 2, 1]


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.sampled_from([0, 1, 2]), min_size=1, max_size=6),
    st.lists(st.tuples(st.floats(0.05, 0.75), st.floats(0.05, 0.85), st.sampled_from([0, 1, 2])), max_size=8),
)
def test_no_detection_is_ever_given_to_two_objects(kinds, seen):
    # Whatever the catalog and the detections (look-alikes, too many or too few), the assignment is
    # one to one, and a detection only goes to an object whose height puts it on a support.
    catalog = np.array([PUDDING, CAN, [0.085, 0.085, 0.033]])
    sizes = catalog[kinds]
    detections = [_det([x, y], catalog[k, 2], catalog[k, :2]) for x, y, k in seen]
    assigned = identify(detections, sizes, np.full((len(sizes), 3), np.nan))
    used = [d for d in assigned if d is not None]
    assert len(used) == len(set(used))
    for i, d in enumerate(assigned):
        if d is not None:
            assert abs(detections[d].top - sizes[i, 2]) <= 0.015
    per_kind = {k: sum(1 for x in seen if x[2] == k) for k in range(3)}
    for k in range(3):  # every kind gets as many detections as it has objects or detections
        objects = [i for i, kind in enumerate(kinds) if kind == k]
        got = sum(assigned[i] is not None for i in objects)
        assert got == min(len(objects), per_kind[k])


@pytest.mark.parametrize("second_view", [True, False])
def test_an_object_the_first_view_misses_is_looked_for_from_the_second(second_view):
    # A 25 cm wall in front of a tuna can: the camera in front cannot see it. With the second view
    # the robot looks again from behind the table and finds it; without, the can stays unknown, and
    # there is nothing to plan on (the runner ends the episode not_found).
    sizes = np.array([[0.3, 0.05, 0.25], [0.085, 0.085, 0.033], PUDDING])
    pos = np.array([[0.4, 0.4, 0.0], [0.4, 0.48, 0.0], [0.15, 0.7, 0.0]])
    goal = pos.copy()
    goal[2, :2] = [0.6, 0.7]
    scene = Scene(["wall", "tuna", "pudding"], sizes, pos, goal, Table())
    overrides = ["perception=camera", "executor=teleport", f"sim.camera.second_view={second_view}"]
    world = SimWorld(to_schema(compose_config("rollout", overrides)))
    try:
        world.reset(scene, [0, 0, 0])
        belief = world.observe(scene)
        assert len(world.frames) == (2 if second_view else 1)
        if second_view:
            assert len(world.lost) == 0
            np.testing.assert_allclose(belief.pos, scene.pos, atol=4e-3)
        else:
            assert world.lost.tolist() == [1] and np.isnan(world.belief[1]).all()
            assert world.stats.failure == keys.SIM_NOT_FOUND
    finally:
        world.close()
