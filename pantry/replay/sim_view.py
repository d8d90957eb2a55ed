"""The simulated robot in a replay: its camera, depth and segmentation, the hand's path, and the
boxes where perception put them beside where the simulator has them.

    log_sim_episode_start(rec, header)    # clears the last episode's, names the segmentation codes
    log_sim_step(rec, header, obs)        # at the step's time (tick / episode / step timelines)

Entities (keys.ENTITY_*): `world/camera` (rr.Transform3D: its pose in the world, and
rr.Pinhole, OpenCV axes) with `world/camera/rgb` (rr.Image, the colour image),
`world/camera/depth` (rr.DepthImage, metres) and `world/camera/segmentation`
(rr.SegmentationImage, object i as class i + 1) under it, so the viewer projects both into the 3-D scene; `world/gripper/path`
(rr.LineStrips3D, the hand's path during the move chosen at the step) and
`world/gripper/hand` (where it ended); `world/perceived/<i>` and `world/true/<i>`
(wireframe boxes: perceived in orange, the simulator's truth in white).
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from pantry import keys
from pantry.rollout.logs.foxglove_scene import box_center
from pantry.rollout.records import EpisodeHeader
from pantry.sim.loop_log import SimObservation
from pantry.sim.scene import object_colour

PERCEIVED_COLOR = (255, 140, 0, 255)
TRUE_COLOR = (255, 255, 255, 255)
GRIPPER_COLOR = (230, 30, 200, 255)
SIM_ENTITIES = (
    keys.ENTITY_PERCEIVED,
    keys.ENTITY_TRUE,
    keys.ENTITY_GRIPPER_PATH,
    keys.ENTITY_GRIPPER,
    keys.ENTITY_CAMERA_DEPTH,
    keys.ENTITY_CAMERA_SEGMENTATION,
    keys.ENTITY_CAMERA_RGB,
)


def _rgb8(colour: tuple[float, ...]) -> tuple[int, int, int]:
    r, g, b = (round(255 * c) for c in colour[:3])
    return (r, g, b)


def log_sim_episode_start(rec: rr.RecordingStream, header: EpisodeHeader) -> None:
    for path in SIM_ENTITIES:
        rec.log(path, rr.Clear(recursive=True))
    classes = [
        rr.AnnotationInfo(id=keys.SEG_NONE, label="nothing", color=(0, 0, 0)),
        rr.AnnotationInfo(id=keys.SEG_TABLE, label="table", color=(120, 100, 80)),
        rr.AnnotationInfo(id=keys.SEG_ARM, label="arm", color=(200, 200, 200)),
    ]
    for i in range(header.n_objects):
        label = f"{i} {header.object_types[i]}"
        classes.append(rr.AnnotationInfo(id=i + 1, label=label, color=_rgb8(object_colour(i))))
    rec.log(keys.ENTITY_CAMERA_SEGMENTATION, rr.AnnotationContext(classes))


def _boxes(rec: rr.RecordingStream, root: str, header: EpisodeHeader, poses: np.ndarray, colour) -> None:
    for i in range(header.n_objects):
        path = f"{root}/{i}"
        if np.isnan(poses[i]).any():
            rec.log(path, rr.Clear(recursive=False))  # not seen: nothing is drawn, nothing invented
            continue
        box = rr.Boxes3D(
            centers=[box_center(poses[i], header.sizes[i])],
            half_sizes=[header.sizes[i] / 2.0],
            colors=[colour],
            fill_mode="majorwireframe",
        )
        rec.log(path, box)


def log_sim_step(rec: rr.RecordingStream, header: EpisodeHeader, obs: SimObservation) -> None:
    if obs.K is not None:
        rec.log(
            keys.ENTITY_CAMERA,
            rr.Transform3D(
                translation=obs.camera_position, quaternion=rr.Quaternion(xyzw=obs.camera_orientation)
            ),
            rr.Pinhole(
                image_from_camera=obs.K,
                resolution=[obs.width, obs.height],
                camera_xyz=rr.ViewCoordinates.RDF,
            ),
        )
    if obs.depth is not None:
        rec.log(keys.ENTITY_CAMERA_DEPTH, rr.DepthImage(obs.depth, meter=1.0))
    if obs.segmentation is not None:
        rec.log(keys.ENTITY_CAMERA_SEGMENTATION, rr.SegmentationImage(obs.segmentation))
    if obs.rgb is not None:
        rec.log(keys.ENTITY_CAMERA_RGB, rr.Image(obs.rgb, color_model="RGB"))
    _boxes(rec, keys.ENTITY_PERCEIVED, header, obs.perceived, PERCEIVED_COLOR)
    _boxes(rec, keys.ENTITY_TRUE, header, obs.truth, TRUE_COLOR)
    if len(obs.gripper):
        rec.log(keys.ENTITY_GRIPPER_PATH, rr.LineStrips3D([obs.gripper], colors=[GRIPPER_COLOR], radii=0.002))
        rec.log(keys.ENTITY_GRIPPER, rr.Points3D(obs.gripper[-1:], colors=[GRIPPER_COLOR], radii=0.01))
    else:
        rec.log(keys.ENTITY_GRIPPER_PATH, rr.Clear(recursive=False))
        rec.log(keys.ENTITY_GRIPPER, rr.Clear(recursive=False))
