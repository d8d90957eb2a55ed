"""The simulator's part of a rollout log: camera, depth, segmentation, perceived poses, gripper path.

    log = RolloutLogWriter(path, ..., sim=True)       # registers these topics too
    log.write_step(step); log.write_observation(obs)  # after each state of a simulated rollout
    log.write_gripper(episode, step, positions, quats)  # after the move of that step
    read_rollout_log(path).episodes[0].sim[3]           # SimObservation of step 3

Per step, at the step's log time: `pantry.Perception` (the simulator's true poses,
the perceived ones, null where perception saw nothing, and the camera's pose in the
world), then Foxglove's `CameraCalibration`, the depth image (`RawImage` 16UC1,
millimetres, 0 = no reading), the segmentation (`RawImage` mono8: 0 nothing,
object i as i + 1, SEG_TABLE, SEG_ARM) and the colour image (`RawImage` rgb8). The hand's poses along the move chosen at
that step follow as `PoseInFrame` messages spread over the time up to the next step,
so Foxglove plays the gripper moving, and a `FrameTransform` from `world` to `camera`
places the images in the 3-D scene. Only the first camera is logged. The images and the
transform are foxglove-sdk's own typed messages (protobuf: pixels as bytes); the rest are
JSON under the official JSON Schemas (pantry/sim/schemas/, from foxglove-sdk).
"""

from __future__ import annotations

import base64
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pantry import keys
from pantry.records_equal import records_equal

SCHEMA_DIR = Path(__file__).with_name("schemas")
GRIPPER_EVERY = 4  # log every 4th waypoint of a move (4 cm apart): the path stays smooth, the log small


def _official(name: str) -> dict[str, Any]:
    return json.loads((SCHEMA_DIR / f"{name}.json").read_text())


_VEC = {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}
PERCEPTION_SCHEMA: dict[str, Any] = {
    "title": keys.SCHEMA_SIM_PERCEPTION,
    "description": "Where the simulator has each object and where perception put it (null: not seen)",
    "type": "object",
    "properties": {
        "episode": {"type": "integer", "minimum": 0},
        "step": {"type": "integer", "minimum": 0},
        "truth": {"type": "array", "items": _VEC},
        "perceived": {"type": "array", "items": {"oneOf": [_VEC, {"type": "null"}]}},
        "camera": {
            "type": ["object", "null"],
            "properties": {
                "position": _VEC,
                "orientation": {"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4},
            },
        },
    },
    "required": ["episode", "step", "truth", "perceived", "camera"],
}

SIM_SCHEMAS: dict[str, tuple[str, dict[str, Any]]] = {  # topic -> (schema name, JSON Schema)
    keys.TOPIC_SIM_PERCEPTION: (keys.SCHEMA_SIM_PERCEPTION, PERCEPTION_SCHEMA),
    keys.TOPIC_CAMERA_CALIBRATION: (
        keys.SCHEMA_CAMERA_CALIBRATION,
        _official(keys.SCHEMA_CAMERA_CALIBRATION),
    ),
    keys.TOPIC_CAMERA_DEPTH: (keys.SCHEMA_RAW_IMAGE, _official(keys.SCHEMA_RAW_IMAGE)),
    keys.TOPIC_CAMERA_SEGMENTATION: (keys.SCHEMA_RAW_IMAGE, _official(keys.SCHEMA_RAW_IMAGE)),
    keys.TOPIC_CAMERA_RGB: (keys.SCHEMA_RAW_IMAGE, _official(keys.SCHEMA_RAW_IMAGE)),
    keys.TOPIC_GRIPPER: (keys.SCHEMA_POSE_IN_FRAME, _official(keys.SCHEMA_POSE_IN_FRAME)),
}


# The camera's images go as foxglove.RawImage encoded by foxglove-sdk (protobuf: the pixels as
# bytes), not as JSON with base64 pixels (a third larger, and encoded and decoded in Python).
BINARY_TOPICS = frozenset({keys.TOPIC_CAMERA_DEPTH, keys.TOPIC_CAMERA_SEGMENTATION, keys.TOPIC_CAMERA_RGB})


@dataclass(eq=False)
class SimObservation:
    """What the simulated robot saw at one step, and how its hand moved after it."""

    episode: int
    step: int
    truth: np.ndarray  # (n, 3) the simulator's poses (pantry's convention)
    perceived: np.ndarray  # (n, 3) perception's poses, NaN rows where it saw nothing
    K: np.ndarray | None = None  # (3, 3) intrinsics; None with perception=truth (no camera)
    width: int = 0
    height: int = 0
    camera_position: np.ndarray | None = None  # (3,) the optical centre in the world
    camera_orientation: np.ndarray | None = None  # (4,) xyzw, world-from-camera (OpenCV axes)
    depth: np.ndarray | None = None  # (H, W) float32 metres, 0 = no reading (millimetre steps when read back)
    segmentation: np.ndarray | None = None  # (H, W) uint8 SEG codes
    rgb: np.ndarray | None = None  # (H, W, 3) uint8 colour image
    gripper: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (m, 3) hand positions
    gripper_orientation: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # (m, 4) xyzw

    __eq__ = records_equal


def quaternion(rotation: np.ndarray) -> np.ndarray:
    """xyzw of a rotation matrix (the largest-diagonal branch keeps it well conditioned)."""
    m = np.asarray(rotation, float)
    trace = np.trace(m)
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    else:
        k = int(np.argmax(np.diag(m)))
        i, j = (k + 1) % 3, (k + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[k, k] - m[i, i] - m[j, j])
        q = [0.0, 0.0, 0.0, (m[j, i] - m[i, j]) / s]
        q[k], q[i], q[j] = s / 4, (m[i, k] + m[k, i]) / s, (m[j, k] + m[k, j]) / s
    return np.array(q) / np.linalg.norm(q)


def segmentation_codes(
    seg: np.ndarray, object_of: dict[int, int], table: set[int], arm: set[int]
) -> np.ndarray:
    """Body ids of a rendered segmentation as SEG codes (uint8)."""
    out = np.full(seg.shape, keys.SEG_NONE, dtype=np.uint8)
    for body, i in object_of.items():
        out[seg == body] = min(i + 1, keys.SEG_ARM - 1)
    out[np.isin(seg, list(table))] = keys.SEG_TABLE
    out[np.isin(seg, list(arm))] = keys.SEG_ARM
    return out


# --- encoding -------------------------------------------------------------------


def stamp(time_ns: int) -> dict[str, int]:
    return {"sec": time_ns // 1_000_000_000, "nsec": time_ns % 1_000_000_000}


def _floats(a: np.ndarray) -> list:
    return np.asarray(a, float).tolist()


def to_perception(obs: SimObservation) -> dict[str, Any]:
    camera = None
    if obs.camera_position is not None:
        camera = {"position": _floats(obs.camera_position), "orientation": _floats(obs.camera_orientation)}
    return {
        "episode": obs.episode,
        "step": obs.step,
        "truth": _floats(obs.truth),
        "perceived": [None if np.isnan(row).any() else _floats(row) for row in obs.perceived],
        "camera": camera,
    }


def to_calibration(obs: SimObservation, time_ns: int) -> dict[str, Any]:
    K = np.asarray(obs.K, float)
    P = np.concatenate([K, np.zeros((3, 1))], axis=1)
    return {
        "timestamp": stamp(time_ns),
        "frame_id": keys.CAMERA_FRAME_ID,
        "width": obs.width,
        "height": obs.height,
        "distortion_model": "plumb_bob",
        "D": [0.0] * 5,
        "K": _floats(K.ravel()),
        "R": _floats(np.eye(3).ravel()),
        "P": _floats(P.ravel()),
    }


def raw_image_schema():
    """foxglove-sdk's own schema of foxglove.RawImage (protobuf descriptors)."""
    from foxglove.messages import RawImage

    return RawImage.get_schema()


def encode_raw_image(pixels: np.ndarray, encoding: str, time_ns: int) -> bytes:
    """`pixels` (H, W) or (H, W, C) as a foxglove.RawImage in frame `camera`, encoded by foxglove-sdk."""
    from foxglove.messages import RawImage, Timestamp

    height, width = pixels.shape[:2]
    channels = pixels.shape[2] if pixels.ndim == 3 else 1
    return RawImage(
        timestamp=Timestamp(sec=time_ns // 1_000_000_000, nsec=time_ns % 1_000_000_000),
        frame_id=keys.CAMERA_FRAME_ID,
        width=width,
        height=height,
        encoding=encoding,
        step=width * channels * pixels.dtype.itemsize,
        data=np.ascontiguousarray(pixels).tobytes(),
    ).encode()


_PROTOBUF_CLASSES: dict[bytes, Any] = {}


def decode_raw_image(schema: bytes, data: bytes) -> dict[str, Any]:
    """A protobuf foxglove.RawImage, decoded with the schema the log itself carries, as the
    fields the JSON form has (`data` as bytes)."""
    cls = _PROTOBUF_CLASSES.get(schema)
    if cls is None:
        from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

        pool = descriptor_pool.DescriptorPool()
        for file in descriptor_pb2.FileDescriptorSet.FromString(schema).file:
            pool.Add(file)
        cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(keys.SCHEMA_RAW_IMAGE))
        _PROTOBUF_CLASSES[schema] = cls
    msg = cls.FromString(data)
    return {
        "width": msg.width,
        "height": msg.height,
        "encoding": msg.encoding,
        "step": msg.step,
        "data": msg.data,
    }


def frame_transform_schema():
    """foxglove-sdk's own schema of foxglove.FrameTransform (protobuf descriptors)."""
    from foxglove.messages import FrameTransform

    return FrameTransform.get_schema()


def camera_transform(obs: SimObservation, time_ns: int) -> bytes:
    """The camera's pose in the world as a foxglove.FrameTransform from `world` to `camera`,
    encoded by foxglove-sdk: Foxglove places the camera's images (frame `camera`) in the 3-D
    scene (frame `world`) with it."""
    from foxglove.messages import FrameTransform, Quaternion, Timestamp, Vector3

    x, y, z = (float(v) for v in obs.camera_position)
    qx, qy, qz, qw = (float(v) for v in obs.camera_orientation)
    return FrameTransform(
        timestamp=Timestamp(sec=time_ns // 1_000_000_000, nsec=time_ns % 1_000_000_000),
        parent_frame_id=keys.SCENE_FRAME_ID,
        child_frame_id=keys.CAMERA_FRAME_ID,
        translation=Vector3(x=x, y=y, z=z),
        rotation=Quaternion(x=qx, y=qy, z=qz, w=qw),
    ).encode()


def depth_millimetres(depth: np.ndarray) -> np.ndarray:
    return np.clip(np.round(np.asarray(depth, np.float64) * 1000.0), 0, 65535).astype("<u2")


def to_pose(position: np.ndarray, orientation: np.ndarray, time_ns: int) -> dict[str, Any]:
    x, y, z = _floats(position)
    qx, qy, qz, qw = _floats(orientation)
    return {
        "timestamp": stamp(time_ns),
        "frame_id": keys.SCENE_FRAME_ID,
        "pose": {"position": {"x": x, "y": y, "z": z}, "orientation": {"x": qx, "y": qy, "z": qz, "w": qw}},
    }


# --- decoding -------------------------------------------------------------------


def _image(msg: dict[str, Any], dtype: str, channels: int = 1) -> np.ndarray:
    raw = msg["data"]  # bytes from a protobuf image; base64 text from a log of format 2
    data = np.frombuffer(raw if isinstance(raw, bytes) else base64.b64decode(raw), dtype=dtype)
    shape = (int(msg["height"]), int(msg["width"])) + ((channels,) if channels > 1 else ())
    return data.reshape(shape)


def absorb(sim: dict[int, SimObservation], episode: int, topic: str, msg: dict[str, Any]) -> None:
    """Add one decoded simulator message to an episode's observations (keyed by step).

    A perception message opens a step; the Foxglove messages after it belong to it
    (they carry no episode or step of their own). Raises KeyError / ValueError on
    malformed messages (the reader turns them into PantryError).
    """
    if topic == keys.TOPIC_SIM_PERCEPTION:
        if int(msg["episode"]) != episode:
            raise ValueError(f"perception of episode {msg['episode']} inside episode {episode}")
        truth = np.array(msg["truth"], dtype=np.float64).reshape(-1, 3)
        perceived = np.array(
            [[np.nan] * 3 if row is None else row for row in msg["perceived"]], dtype=np.float64
        ).reshape(-1, 3)
        obs = SimObservation(episode, int(msg["step"]), truth, perceived)
        if msg["camera"] is not None:
            obs.camera_position = np.array(msg["camera"]["position"], dtype=np.float64)
            obs.camera_orientation = np.array(msg["camera"]["orientation"], dtype=np.float64)
        sim[obs.step] = obs
        return
    if not sim:
        raise ValueError(f"a {topic} message before any perception message")
    obs = next(reversed(sim.values()))
    if topic == keys.TOPIC_CAMERA_CALIBRATION:
        obs.K = np.array(msg["K"], dtype=np.float64).reshape(3, 3)
        obs.width, obs.height = int(msg["width"]), int(msg["height"])
    elif topic == keys.TOPIC_CAMERA_DEPTH:
        obs.depth = (_image(msg, "<u2").astype(np.float32) / np.float32(1000.0)).astype(np.float32)
    elif topic == keys.TOPIC_CAMERA_SEGMENTATION:
        obs.segmentation = _image(msg, "u1").copy()
    elif topic == keys.TOPIC_CAMERA_RGB:
        obs.rgb = _image(msg, "u1", 3).copy()
    elif topic == keys.TOPIC_GRIPPER:
        position, orientation = msg["pose"]["position"], msg["pose"]["orientation"]
        row = np.array([[position[a] for a in "xyz"]], dtype=np.float64)
        quat = np.array([[orientation[a] for a in "xyzw"]], dtype=np.float64)
        obs.gripper = np.vstack([obs.gripper, row])
        obs.gripper_orientation = np.vstack([obs.gripper_orientation, quat])
