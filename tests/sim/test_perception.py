"""The camera model agrees with PyBullet's renderer; perception recovers poses and says what it missed."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest

from pantry.sim.camera import Camera
from pantry.sim.perception import perceive, top_face
from pantry.sim.scene import SimScene
from pantry.world import Scene, Table, sample_scene


@pytest.fixture(scope="module")
def sim(rollout_cfg):
    with SimScene(rollout_cfg.sim) as sim:
        yield sim


def scene_of(sizes, pos) -> Scene:
    sizes, pos = np.array(sizes, float), np.array(pos, float)
    return Scene([f"box{i}" for i in range(len(sizes))], sizes, pos, pos.copy(), Table())


def ray_to_plane(eye, target, fov_y, width, height, u, v, plane_z):
    """Depth along the optical axis where pixel (u, v)'s ray meets z = plane_z, derived by hand:
    the ray leaves the eye through the pixel's sample point on an image plane one unit ahead.
    ER_TINY_RENDERER samples the pixel's lower-left corner in OpenGL's bottom-up rows, which is
    (u, v + 1) in top-down image coordinates."""
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0, 0, 1])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    f = (height / 2) / np.tan(np.radians(fov_y) / 2)
    direction = forward + right * (u - width / 2) / f + down * (v + 1 - height / 2) / f
    t = (plane_z - eye[2]) / direction[2]  # eye + t * direction lies on the plane
    return t  # forward has unit length and direction's forward component is 1: t is the depth


def test_depth_at_chosen_pixels_matches_the_pinhole_model(sim, rollout_cfg):
    cfg = replace(rollout_cfg.sim.camera, width=64, height=48)
    box = [0.3, 0.3, 0.1]
    sim.load(scene_of([box], [[0.4, 0.45, 0.0]]))
    camera = Camera(cfg)
    frame = camera.render(sim.client)
    eye, target = np.array(cfg.eye), np.array(cfg.target)
    box_body = sim.body_ids[0]
    checked = {"table": 0, "box": 0}
    for u, v in [(32, 42), (16, 40), (48, 40), (32, 24), (30, 21), (20, 14)]:
        body = frame.segmentation[v, u]
        plane = 0.1 if body == box_body else 0.0
        expected = ray_to_plane(eye, target, cfg.fov_y, cfg.width, cfg.height, u, v, plane)
        point = eye + expected * camera.rotation[:, 2]  # sanity: the point is where the plane is hit
        assert frame.depth[v, u] == pytest.approx(expected, abs=2e-3), (u, v, point)
        checked["box" if body == box_body else "table"] += 1
    assert checked["box"] >= 1 and checked["table"] >= 1


def test_noise_free_poses_are_recovered_within_4_mm(sim, rollout_cfg):
    # Spread out, nothing hides anything: every object is seen and placed within 4 mm, with no prior.
    sizes = [[0.06, 0.158, 0.21], [0.085, 0.085, 0.033], [0.05, 0.097, 0.082], [0.038, 0.089, 0.175]]
    pos = [[0.15, 0.2, 0.0], [0.6, 0.2, 0.0], [0.2, 0.7, 0.0], [0.6, 0.75, 0.0]]
    scene = scene_of(sizes, pos)
    sim.load(scene)
    camera = Camera(rollout_cfg.sim.camera)
    estimate = perceive([camera.render(sim.client)], [camera], set(sim.table_ids), scene.sizes)
    assert estimate.seen.all()
    assert np.linalg.norm(estimate.pos - scene.pos, axis=1).max() <= 4e-3
    assert np.abs(estimate.yaw).max() <= np.radians(1.0)


def _matched_errors(estimate, truth: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """Per object, metres from the truth, look-alikes (one size) matched to their nearest bodies."""
    from scipy.optimize import linear_sum_assignment

    body = np.arange(len(sizes))
    _, group = np.unique(sizes, axis=0, return_inverse=True)
    for g in np.unique(group.ravel()):
        members = np.flatnonzero(group.ravel() == g)
        if len(members) > 1 and estimate.seen[members].all():
            cost = np.linalg.norm(estimate.pos[members][:, None] - truth[members][None], axis=2)
            rows, cols = linear_sum_assignment(cost)
            body[members[rows]] = members[cols]
    return np.linalg.norm(estimate.pos - truth[body], axis=1)


def test_every_pose_of_rendered_scenes_is_recovered_from_no_belief(sim):
    # world=sim scenes of 5 objects (stacks of two, look-alikes among them), settled, one view and no
    # prior at all: every object found, each within 6 mm of where the simulator has it, and
    # look-alikes never given the same detection.
    from pantry.cli.app import compose_config, to_schema

    cfg = to_schema(compose_config("rollout", ["perception=camera", "executor=arm", "world=sim"]))
    camera = Camera(cfg.sim.camera)
    errors, stacked = [], 0
    for k in range(4):
        scene = sample_scene(np.random.default_rng([2000, k]), 5, cfg.world, cfg.sim.stack_inset, True)
        sim.load(scene)
        sim.settle()
        truth = sim.poses()
        stacked += int((truth[:, 2] > 1e-3).sum())
        estimate = perceive([camera.render(sim.client)], [camera], set(sim.table_ids), scene.sizes)
        assert estimate.seen.all()
        assert len({tuple(row) for row in estimate.pos.round(6)}) == scene.n  # no detection used twice
        errors += _matched_errors(estimate, truth, scene.sizes).tolist()
    assert stacked >= 2
    assert max(errors) <= 6e-3 and np.median(errors) <= 2e-3


@pytest.mark.parametrize("yaw", [0.05, -0.12, 0.3])
def test_yaw_is_read_from_the_top_face(sim, rollout_cfg, yaw):
    import pybullet as p

    sizes = [[0.06, 0.158, 0.21], [0.085, 0.085, 0.033], [0.05, 0.097, 0.082]]
    pos = [[0.2, 0.3, 0.0], [0.6, 0.25, 0.0], [0.45, 0.65, 0.0]]
    scene = scene_of(sizes, pos)
    sim.load(scene)
    for i in range(scene.n):  # each box turned about its vertical axis through its centre
        centre, _ = p.getBasePositionAndOrientation(sim.body_ids[i], physicsClientId=sim.client)
        quat = p.getQuaternionFromEuler([0.0, 0.0, yaw])
        p.resetBasePositionAndOrientation(sim.body_ids[i], centre, quat, physicsClientId=sim.client)
    camera = Camera(rollout_cfg.sim.camera)
    estimate = perceive([camera.render(sim.client)], [camera], set(sim.table_ids), scene.sizes)
    assert estimate.seen.all()
    assert np.abs(estimate.yaw - yaw).max() <= np.radians(1.5)
    assert np.linalg.norm(estimate.pos - scene.pos, axis=1).max() <= 5e-3


def median_error(sim, rollout_cfg, noise: float, dropout: float) -> float:
    camera = Camera(replace(rollout_cfg.sim.camera, depth_noise=noise, dropout=dropout))
    errors = []
    for k in range(3):
        scene = sample_scene(np.random.default_rng([11, k]), 10, rollout_cfg.world)
        sim.load(scene)
        frame = camera.render(sim.client, np.random.default_rng(k))
        estimate = perceive([frame], [camera], set(sim.table_ids), scene.sizes, scene.pos)
        errors += list(np.linalg.norm(estimate.pos - scene.pos, axis=1)[estimate.seen])
    return float(np.median(errors))


def test_errors_grow_with_depth_noise(sim, rollout_cfg):
    clean = median_error(sim, rollout_cfg, 0.0, 0.0)
    noisy = median_error(sim, rollout_cfg, 0.005, 0.1)
    noisier = median_error(sim, rollout_cfg, 0.02, 0.2)
    assert clean <= 5e-3
    assert clean < noisy < noisier


def test_a_hidden_object_is_reported_missing_not_invented(sim, rollout_cfg):
    # A 25 cm wall between the camera (in front, y < 0) and a tuna can just behind it: the first view
    # misses the can; the second, from behind the table, finds it.
    sizes = [[0.3, 0.05, 0.25], [0.085, 0.085, 0.033], [0.05, 0.097, 0.082]]
    pos = [[0.4, 0.4, 0.0], [0.4, 0.48, 0.0], [0.15, 0.7, 0.0]]
    scene = scene_of(sizes, pos)
    sim.load(scene)
    camera = Camera(rollout_cfg.sim.camera)
    estimate = perceive([camera.render(sim.client)], [camera], set(sim.table_ids), scene.sizes)
    assert estimate.seen.tolist() == [True, False, True]
    assert np.isnan(estimate.pos[1]).all()
    behind = Camera(rollout_cfg.sim.camera, mirrored=True)
    again = perceive([behind.render(sim.client)], [behind], set(sim.table_ids), scene.sizes)
    assert again.seen[1] and np.linalg.norm(again.pos[1] - scene.pos[1]) <= 4e-3


def test_a_box_under_another_of_its_footprint_is_found_under_it(sim, rollout_cfg):
    # Two sugar boxes, one exactly on the other: the lower one's top face is wholly hidden and the
    # camera sees only its front side. Its instance is there, its height says which catalog object
    # it is, and it stands under the box on it; the upper box's face is level and seen.
    sugar = [0.038, 0.089, 0.175]
    scene = scene_of(
        [sugar, sugar, [0.05, 0.097, 0.082]], [[0.4, 0.083, 0.0], [0.4, 0.083, 0.175], [0.6, 0.5, 0]]
    )
    sim.load(scene)
    camera = Camera(rollout_cfg.sim.camera)
    estimate = perceive([camera.render(sim.client)], [camera], set(sim.table_ids), scene.sizes)
    assert estimate.seen.all()
    errors = _matched_errors(estimate, scene.pos, scene.sizes)
    assert errors.max() < 4e-3


def test_top_face_by_hand_and_with_no_point_near_the_percentile() -> None:
    # 96 points of a face at 0.30 m, 4 a millimetre lower: the face is the 96 plus those within tol
    level = np.c_[np.zeros((100, 2)), np.r_[np.full(96, 0.30), np.full(4, 0.299)]]
    face, top = top_face(level, tol=0.0015)
    assert len(face) == 100 and top == pytest.approx(0.30)
    face, top = top_face(level, tol=0.0005)
    assert len(face) == 96 and top == pytest.approx(0.30)
    # 98 points at 0.10 m and 2 stray ones at 0.50 m: the 98th percentile interpolates to 0.108,
    # 8 mm from every point; the face is empty, with no NaN height and no numpy warning
    stray = np.c_[np.zeros((100, 2)), np.r_[np.full(98, 0.10), np.full(2, 0.50)]]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        face, top = top_face(stray, tol=0.0015)
    assert len(face) == 0 and top == pytest.approx(np.quantile(stray[:, 2], 0.98))
