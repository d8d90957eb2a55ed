"""The camera model agrees with PyBullet's renderer; perception recovers poses and says what it missed."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pantry.sim.camera import Camera
from pantry.sim.perception import perceive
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
    # Spread out, nothing hides anything: every object is seen and placed within 4 mm.
    sizes = [[0.06, 0.158, 0.21], [0.085, 0.085, 0.033], [0.05, 0.097, 0.082], [0.038, 0.089, 0.175]]
    pos = [[0.15, 0.2, 0.0], [0.6, 0.2, 0.0], [0.2, 0.7, 0.0], [0.6, 0.75, 0.0]]
    scene = scene_of(sizes, pos)
    sim.load(scene)
    camera = Camera(rollout_cfg.sim.camera)
    estimate = perceive([camera.render(sim.client)], [camera], set(sim.table_ids), scene.sizes, scene.pos)
    assert estimate.seen.all()
    assert np.linalg.norm(estimate.pos - scene.pos, axis=1).max() <= 4e-3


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
    # A 25 cm wall between the camera (in front, y < 0) and a tuna can just behind it.
    sizes = [[0.3, 0.05, 0.25], [0.085, 0.085, 0.033], [0.05, 0.097, 0.082]]
    pos = [[0.4, 0.4, 0.0], [0.4, 0.48, 0.0], [0.15, 0.7, 0.0]]
    scene = scene_of(sizes, pos)
    sim.load(scene)
    camera = Camera(rollout_cfg.sim.camera)
    estimate = perceive([camera.render(sim.client)], [camera], set(sim.table_ids), scene.sizes, scene.pos)
    assert estimate.seen.tolist() == [True, False, True]
    assert np.isnan(estimate.pos[1]).all()


def test_a_box_under_another_of_its_footprint_is_missing_not_misplaced(sim, rollout_cfg):
    # Two sugar boxes, one exactly on the other: the lower one's top face is wholly hidden and
    # the camera sees only its front side, whose upper edge is no top face (it lies 44.5 mm,
    # half the box's depth, in front of the footprint centre).
    sugar = [0.038, 0.089, 0.175]
    scene = scene_of([sugar, sugar], [[0.4, 0.083, 0.0], [0.4, 0.083, 0.175]])
    sim.load(scene)
    camera = Camera(rollout_cfg.sim.camera)
    estimate = perceive([camera.render(sim.client)], [camera], set(sim.table_ids), scene.sizes, scene.pos)
    assert estimate.seen.tolist() == [False, True]
    assert np.linalg.norm(estimate.pos[1] - scene.pos[1]) < 4e-3
