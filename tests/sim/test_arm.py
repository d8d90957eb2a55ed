"""The rail-mounted Panda reaches the whole table gripper-down, moves boxes, refuses collisions."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pybullet as p
import pytest

from pantry import keys
from pantry.sim.arm import Arm
from pantry.sim.scene import SimScene
from pantry.world import Scene, Table


@pytest.fixture(scope="module")
def sim(rollout_cfg):
    with SimScene(rollout_cfg.sim) as sim:
        sim.arm = Arm(sim)  # one Panda per physics client; loading a scene keeps it
        yield sim


def test_every_point_of_work_area_and_strip_is_reachable_gripper_down(sim, rollout_cfg):
    arm = sim.arm
    arm.go_home()
    table = Table()
    down = np.array([0.0, 0.0, -1.0])
    for x in np.linspace(0.014, table.width - 0.014, 4):
        for y in np.linspace(0.014, table.total_depth - 0.014, 5):
            for z in (0.0165, 0.3, 0.9):  # the lowest grasp (tuna can) to the highest safe height
                q, miss = arm.panda.reach(np.array([x, y, z]), None, 0.03)
                assert miss < 1e-3, (x, y, z, miss)
                hand, quat = arm.panda.hand_pose()  # the solver left the arm at its solution
                axis = np.array(p.getMatrixFromQuaternion(quat.tolist())).reshape(3, 3)[:, 2]
                assert axis @ down > 0.999
                lower, upper = arm.panda._lower, arm.panda._upper
                assert np.all(q[1:8] >= lower - 1e-6) and np.all(q[1:8] <= upper + 1e-6)


def scene_of(sizes, pos) -> Scene:
    sizes, pos = np.array(sizes, float), np.array(pos, float)
    return Scene([f"box{i}" for i in range(len(sizes))], sizes, pos, pos.copy(), Table())


def test_a_free_move_lands_where_asked(sim):
    scene = scene_of([[0.05, 0.097, 0.082], [0.085, 0.085, 0.033]], [[0.2, 0.2, 0.0], [0.6, 0.3, 0.0]])
    sim.load(scene)
    arm = sim.arm
    arm.go_home()
    sim.settle()
    dest = np.array([0.6, 0.3, 0.033])  # on top of the tuna can
    result = arm.move(0, sim.poses(), dest)
    assert result.ok, result.reason
    assert np.abs(sim.poses()[0] - dest).max() < 2e-3
    assert np.abs(sim.poses()[1] - scene.pos[1]).max() < 2e-3
    assert result.path_length > 2 * np.linalg.norm(dest[:2] - scene.pos[0, :2])  # there and back home
    # Driven through physics: no faster than the top speed, and no longer than the steps it took.
    assert result.path_length / sim.cfg.speed <= result.duration <= result.sim_steps * sim.cfg.time_step
    assert len(result.hand_path) > 10


def test_a_move_whose_path_collides_is_refused_and_nothing_moves(sim):
    # The box to pick has a taller neighbour 5 mm away on each of its four sides: on either
    # closing axis a finger would have to pass through one of them.
    centre = np.array([0.4, 0.3])
    target = [0.04, 0.04, 0.08]
    wall = 0.05
    sizes = [target, [0.04, wall, 0.12], [0.04, wall, 0.12], [wall, 0.14, 0.12], [wall, 0.14, 0.12]]
    off = 0.02 + 0.005 + wall / 2
    pos = [
        [*centre, 0.0],
        [centre[0], centre[1] + off, 0.0],
        [centre[0], centre[1] - off, 0.0],
        [centre[0] + off, centre[1], 0.0],
        [centre[0] - off, centre[1], 0.0],
    ]
    scene = scene_of(sizes, pos)
    sim.load(scene)
    arm = sim.arm
    arm.go_home()
    sim.settle()
    before = sim.poses()
    steps = sim.steps
    result = arm.move(0, before, np.array([0.2, 0.75, 0.0]))
    assert not result.ok and result.reason == keys.SIM_COLLISION
    assert sim.steps == steps  # refused before any physics
    np.testing.assert_allclose(sim.poses(), before, atol=1e-9)


def test_loading_the_arm_leaves_no_temporary_files(rollout_cfg, tmp_path, monkeypatch):
    # The rail URDF is written to a temporary folder for PyBullet to read: none may remain.
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    for _ in range(2):
        with SimScene(rollout_cfg.sim) as sim:
            arm = Arm(sim)
            assert p.getNumJoints(arm.panda.body, physicsClientId=sim.client) > 9  # it did load
    assert list(tmp_path.iterdir()) == []


def test_the_finger_rods_lift_the_palm_by_their_length(sim, rollout_cfg):
    # The stock hand mesh ends 0.066 m below the hand's frame and the grasp point is 0.105 m
    # below it (the URDF's numbers): the palm's lowest point is 0.039 m above the grasp point,
    # plus the rods' length.
    arm = sim.arm
    arm.panda.reach(np.array([0.4, 0.3, 0.2]), None, 0.03)
    grasp = arm.panda.hand_pose()[0]
    names = [p.getJointInfo(arm.panda.body, j)[12].decode() for j in range(arm.panda._n)]
    palm = p.getAABB(arm.panda.body, names.index("panda_hand"), physicsClientId=sim.client)
    expected = 0.105 - 0.066 + rollout_cfg.sim.finger_extension
    # PyBullet pads a mesh's bounding box by its collision margin (a few millimetres).
    assert palm[0][2] - grasp[2] == pytest.approx(expected, abs=5e-3)
    arm.go_home()


def test_a_short_box_beside_tall_ones_is_picked_and_put_back_with_the_rods(sim, rollout_cfg):
    # A tuna can (33 mm) with a 190 mm mustard bottle 4 cm away on +x and on +y: the fingers
    # (8 mm margin + 26 mm thick) fit the gaps, but a palm 0.039 m above the grasp point (13 mm
    # up the can) passes 52 mm over the table, far under the bottles' tops, on either closing
    # axis. With rods of 0.15 m or more it passes at 0.202 m or higher, over them. The stock
    # fingers are refused.
    tuna, mustard, gap = [0.085, 0.085, 0.033], [0.058, 0.095, 0.190], 0.04
    pos = [[0.3, 0.3, 0.0], [0.3 + 0.0425 + gap + 0.029, 0.3, 0.0], [0.3, 0.3 + 0.0425 + gap + 0.0475, 0.0]]
    scene = scene_of([tuna, mustard, mustard], pos)
    away = np.array([0.6, 0.15, 0.0])
    with SimScene(replace(rollout_cfg.sim, finger_extension=0.0)) as stock:
        stock_arm = Arm(stock)
        stock.load(scene)
        stock.settle()
        assert stock_arm.move(0, stock.poses(), away).reason == keys.SIM_COLLISION
    assert rollout_cfg.sim.finger_extension >= 0.15
    sim.load(scene)
    sim.arm.go_home()
    sim.settle()
    result = sim.arm.move(0, sim.poses(), away)
    assert result.ok, result.reason
    back = sim.arm.move(0, sim.poses(), scene.pos[0])
    assert back.ok, back.reason
    assert np.abs(sim.poses() - scene.pos).max() < 3e-3


def test_a_box_is_put_down_beside_a_neighbour_closer_than_finger_and_margin(sim):
    # A cracker box (60 x 158 mm: too long for the stroke across y, so the fingers close across
    # x) goes to a spot 23 mm from another cracker box on +x, as tall as it. At the pads the
    # finger is about 18 mm thick (measured: refused at 24 mm gap, passed at 26 mm, with the
    # usual FINGER_MARGIN of 8 mm): every grasp of the usual search is refused. Opened only
    # TIGHT_MARGIN (1 mm) wider than the box, the finger fits: the fallback places the box and
    # leaves the neighbour where it stood.
    cracker = [0.06, 0.158, 0.21]
    gap = 0.023
    start, neighbour = [0.2, 0.25, 0.0], [0.6, 0.3, 0.0]
    dest = np.array([neighbour[0] - 0.06 - gap, 0.3, 0.0])
    scene = scene_of([cracker, cracker], [start, neighbour])
    sim.load(scene)
    arm = sim.arm
    arm.go_home()
    sim.settle()
    before = sim.poses()
    safe = 0.21 + 0.21 - 0.02 + sim.cfg.clearance  # as the planner sets it: over the other box, carrying one
    planner = arm.planner
    planner.use(sim.table, sim.sizes, before)  # the planning client: the believed scene
    planner.start = planner.home.copy()
    for depth in (sim.cfg.grasp_depth, 0.008):
        for quarter in (1, 3):  # across x, both wrist turns
            for shift in planner._shifts(sim.sizes[0], quarter):
                _, reason = planner._check(0, before[0], dest, quarter, safe, [1], depth, shift)
                assert reason == keys.SIM_COLLISION, (depth, quarter, shift)
    result = arm.move(0, before, dest)
    assert result.ok, result.reason
    after = sim.poses()
    assert np.abs(after[0] - dest).max() < 2e-3
    assert np.abs(after[1] - before[1]).max() < 1e-3


def test_a_tuna_can_is_put_down_beside_a_tall_bottle_and_nothing_else_moves(sim):
    # Rollout scene 25 at n = 15 (world=sim, seed 2000), reduced to the boxes that matter: a
    # tuna can goes 8.5 mm from a mustard bottle on -x (no finger fits there: across y only),
    # and a 0.289 m tower elsewhere sets the safe height. The kinematic planner of before
    # crossed IK branches on the way down with the can in the hand and swung it into the
    # bottle; with the box held by friction no branch switch is made while carrying (the
    # can stays on its branch), and the move, driven through physics, leaves the rest alone.
    sizes = [[0.085, 0.085, 0.033], [0.058, 0.095, 0.19], [0.038, 0.089, 0.175], [0.028, 0.085, 0.114]]
    pos = [[0.178, 0.123, 0.0], [0.179, 0.439, 0.0], [0.493, 0.087, 0.0], [0.493, 0.087, 0.175]]
    dest = np.array([0.259, 0.447, 0.0])
    sim.load(scene_of(sizes, pos))
    arm = sim.arm
    arm.go_home()
    sim.settle()
    before = sim.poses()
    result = arm.move(0, before, dest)
    assert result.ok, result.reason
    after = sim.poses()
    assert np.abs(after[0] - dest).max() < 3e-3
    # Physics runs while the arm moves: the tower sways by a millimetre or two (measured 1.6 mm),
    # well inside the judge's disturb_tol.
    assert np.abs(after[1:] - before[1:]).max() < sim.cfg.disturb_tol / 2


def test_a_move_is_driven_through_physics_with_no_reset_of_joints_or_boxes(sim, monkeypatch):
    # Along the path nothing in the simulated world is teleported: every reset PyBullet offers
    # (joints, a body's pose or velocity) is counted in the physics client while the arm moves.
    scene = scene_of([[0.05, 0.097, 0.082], [0.085, 0.085, 0.033]], [[0.2, 0.2, 0.0], [0.6, 0.3, 0.0]])
    sim.load(scene)
    sim.arm.go_home()
    sim.settle()
    resets = []
    for name in (
        "resetJointState",
        "resetJointStatesMultiDof",
        "resetBasePositionAndOrientation",
        "resetBaseVelocity",
    ):
        real = getattr(p, name)

        def spy(*args, _real=real, _name=name, **kwargs):
            if kwargs.get("physicsClientId") == sim.client:
                resets.append(_name)
            return _real(*args, **kwargs)

        monkeypatch.setattr(p, name, spy)
    steps = sim.steps
    result = sim.arm.move(0, sim.poses(), np.array([0.6, 0.3, 0.033]))
    assert result.ok, result.reason
    assert resets == []
    assert sim.steps - steps == result.sim_steps > 1000  # the simulator stepped all along


def test_the_arm_plans_on_the_belief_and_the_carried_box_knocks_what_the_belief_missed(sim):
    # A tall box stands across the path; the robot believes it is elsewhere (a perception
    # error). The plan clears the believed scene, so it goes through the real box's place:
    # driven through physics, the hand or the carried box hits it and knocks it (disturbed).
    scene = scene_of([[0.05, 0.097, 0.082], [0.06, 0.158, 0.21]], [[0.2, 0.3, 0.0], [0.6, 0.3, 0.0]])
    sim.load(scene)
    sim.arm.go_home()
    sim.settle()
    before = sim.poses()
    believed = before.copy()
    believed[1] = [0.4, 0.8, 0.0]  # on the staging strip, out of the way
    dest = np.array([0.6, 0.3, 0.0])  # where the tall box really stands
    result = sim.arm.move(0, believed, dest)
    assert not result.ok
    moved = np.abs(sim.poses()[1] - before[1]).max()
    assert moved > sim.cfg.disturb_tol
    # Whatever physics made of it (the neighbour knocked, the held box knocked out of the grip):
    # a failure of the world, not a refusal of the plan.
    physical = (keys.SIM_DISTURBED, keys.SIM_DROPPED, keys.SIM_UNSTABLE, keys.SIM_SLIPPED)
    assert result.reason.split(" ")[0] in physical


def test_the_fallback_opens_the_fingers_as_wide_as_usual_where_nothing_is_beside_the_box(sim):
    # The fallback plans its descents from the bottom up; before, it also opened each finger
    # only TIGHT_MARGIN (1 mm) wider than the box, whatever was beside it. A tuna can whose
    # usual plan was refused for an IK branch switch alone (n = 5, scene 0) was taken with
    # 1 mm to spare, a perception error of 1.7 mm put a pad on its rim and it flipped over.
    # With nothing near the box, the fallback's opening is the usual one (FINGER_MARGIN).
    from pantry.sim.planner import FINGER_MARGIN

    can = [0.085, 0.085, 0.033]
    sim.load(scene_of([can], [[0.3, 0.3, 0.0]]))
    sim.arm.go_home()
    sim.settle()
    before = sim.poses()
    plan = sim.arm.plan(0, before, np.array([0.5, 0.2, 0.0]), passes=(True,))
    assert not plan.reason, plan.reason
    assert plan.waypoints[0].fingers == pytest.approx(can[0] / 2 + FINGER_MARGIN)


def test_a_box_upside_down_at_its_destination_is_a_placement_that_held(rollout_cfg):
    # The bodies are uniform cuboids: upside down, a box stands as it does upright (the verdict
    # folds the half turn too). Before, the per-move judge called it `unstable` from its tilt of
    # pi alone. A box on its side (pi / 2) is still unstable.
    from pantry.sim.arm import judge

    cfg = rollout_cfg.sim
    before = np.array([[0.2, 0.2, 0.0], [0.5, 0.5, 0.0]])
    dest = np.array([0.3, 0.3, 0.0])
    after = np.array([dest, before[1]])
    assert judge(0, before, after, np.array([np.pi - 0.01, 0.0]), dest, cfg) == ""
    assert judge(0, before, after, np.array([0.01, 0.0]), dest, cfg) == ""
    assert judge(0, before, after, np.array([np.pi / 2, 0.0]), dest, cfg) == keys.SIM_UNSTABLE
    assert judge(0, before, after, np.array([cfg.tilt_tol + 0.01, 0.0]), dest, cfg) == keys.SIM_UNSTABLE


def test_a_box_carried_to_the_strips_far_corner_is_planned_where_the_usual_search_is_refused(sim):
    # Rollout scene 10 at n = 5 (world=sim, seed 2000, its fourth move), the believed scene as
    # perception had it: a 66 mm cube parked from the work area's front right to the staging
    # strip's far left corner. Every grasp of the usual search was refused with nothing in the
    # way: carrying it (no IK branch switch with a box in the grip) ran joint 2 or 5 into its
    # limit. The fallback plans the carried part from each IK branch at the grasp, the rail
    # drifting under the hand if need be (MotionPlanner._carried), and the move is made.
    sizes = [[0.05, 0.097, 0.082], [0.035, 0.11, 0.089], [0.066, 0.066, 0.101], [0.058, 0.095, 0.19]]
    sizes.append([0.038, 0.089, 0.175])
    pos = [[0.3886, 0.104, 0.0], [0.293, 0.1431, 0.0], [0.6014, 0.2152, 0.0], [0.2854, 0.3288, 0.0]]
    pos.append([0.7391, 0.1899, 0.0])
    joints = np.array([0.15, 2.2429, 1.5142, 0.7005, -1.7865, 1.4043, 0.711, 1.4182, 0.027, 0.027])
    dest = np.array([0.033, 0.863, 0.0])
    sim.load(scene_of(sizes, pos))
    arm = sim.arm
    arm.panda.set_joints(joints)  # where the arm's last move left it
    sim.settle()
    before = sim.poses()
    assert arm.plan(2, before, dest, passes=(False,)).reason == keys.SIM_COLLISION
    arm.panda.set_joints(joints)
    result = arm.move(2, before, dest)
    assert result.ok, result.reason
    after = sim.poses()
    assert np.abs(after[2] - dest).max() < 3e-3
    assert np.delete(np.abs(after - before).max(axis=1), 2).max() < sim.cfg.disturb_tol


def test_a_pudding_box_goes_between_two_tall_boxes_across_its_long_side(sim):
    # The pudding box (35 x 110 mm) put 10 mm from a tall box on each side along x: no finger
    # (18 mm thick at the pad) fits on the x axis, so the fingers must close along y, across its
    # 110 mm side. That takes 55 mm + FINGER_CLEARANCE (6) a finger: with the 60 mm stroke of
    # before it was never tried and the move was refused (`collision`: n = 15, scenes 0 and 2);
    # with 65 mm it is made and nothing else moves.
    pudding, tall = [0.035, 0.11, 0.089], [0.038, 0.089, 0.175]
    dest = np.array([0.4, 0.3, 0.0])
    off = pudding[0] / 2 + 0.010 + tall[0] / 2
    pos = [[0.2, 0.6, 0.0], [dest[0] - off, dest[1], 0.0], [dest[0] + off, dest[1], 0.0]]
    sim.load(scene_of([pudding, tall, tall], pos))
    arm = sim.arm
    arm.go_home()
    sim.settle()
    before = sim.poses()
    result = arm.move(0, before, dest)
    assert result.ok, result.reason
    after = sim.poses()
    assert np.abs(after[0] - dest).max() < 3e-3
    assert np.abs(after[1:] - before[1:]).max() < sim.cfg.disturb_tol
