"""A simulated rollout's log carries the camera, depth, segmentation, perceived poses and the
gripper's path, read back in their own terms; `pantry replay` shows them in Rerun."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rerun.chunk import RrdReader

from pantry import keys
from pantry.cli.app import compose_config, to_schema
from pantry.replay.to_rerun import save_rrd
from pantry.rollout.logs.rollout_log import read_rollout_log
from pantry.rollout.runner import rollout
from pantry.sim.planner import HOME_Z


def message_class(schema):
    """The protobuf message class of an MCAP `schema`, built from the descriptors the file carries
    (written here, apart from the reader's own decoder, so the test does not lean on it)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    for file in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


@pytest.fixture(autouse=True)
def _no_analytics(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CI", "1")


@pytest.fixture(scope="module")
def arm_log(tmp_path_factory):
    """One simulated episode of 3 objects, camera and arm, with its log."""
    out = tmp_path_factory.mktemp("simlog") / "run"
    overrides = ["perception=camera", "executor=arm", "world=sim", "n_objects=3", "episodes=1"]
    overrides += [
        f"out={out}",
        "progress=false",
        "log_start=0",
        "sim.camera.width=160",
        "sim.camera.height=120",
    ]
    cfg = to_schema(compose_config("rollout", overrides))
    rollout(cfg)
    return cfg, out / keys.ROLLOUT_MCAP


def quat_matrix(q) -> np.ndarray:
    """Rotation matrix of an xyzw quaternion (textbook formula)."""
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_calibration_matches_the_configured_pinhole(arm_log):
    cfg, path = arm_log
    episode = read_rollout_log(path).episodes[0]
    assert sorted(episode.sim) == [s.step for s in episode.steps]  # every logged state was observed
    obs = episode.sim[0]
    cam = cfg.sim.camera
    f = (cam.height / 2) / np.tan(np.radians(cam.fov_y) / 2)  # hand-derived from the field of view
    np.testing.assert_allclose(obs.K, [[f, 0, cam.width / 2], [0, f, cam.height / 2], [0, 0, 1]])
    assert (obs.width, obs.height) == (cam.width, cam.height)
    np.testing.assert_allclose(obs.camera_position, cam.eye)
    forward = quat_matrix(obs.camera_orientation)[:, 2]  # OpenCV: z looks along the optical axis
    expected = np.subtract(cam.target, cam.eye) / np.linalg.norm(np.subtract(cam.target, cam.eye))
    np.testing.assert_allclose(forward, expected, atol=1e-9)


def test_logged_depth_puts_table_pixels_on_the_table_plane(arm_log):
    # Back-project through the logged K and camera pose alone: table pixels land at z = 0
    # within the depth image's millimetre steps (the renderer's ray sample: v + 1).
    _, path = arm_log
    obs = read_rollout_log(path).episodes[0].sim[0]
    rotation = quat_matrix(obs.camera_orientation)
    table = obs.segmentation == keys.SEG_TABLE
    inner = table.copy()  # away from edges: the slab's front face is table too, but not at z = 0
    for dv in (-3, 3):
        inner[max(dv, 0) : table.shape[0] + min(dv, 0)] &= table[max(-dv, 0) : table.shape[0] + min(-dv, 0)]
    v, u = np.nonzero(inner)
    pick = np.linspace(0, len(u) - 1, 25).astype(int)
    z = obs.depth[v[pick], u[pick]].astype(float)
    K = obs.K
    cam = np.stack([(u[pick] - K[0, 2]) / K[0, 0] * z, (v[pick] + 1 - K[1, 2]) / K[1, 1] * z, z], axis=1)
    world = cam @ rotation.T + obs.camera_position
    assert np.abs(world[:, 2]).max() < 2e-3


def test_segmentation_and_perception_agree_with_the_truth(arm_log):
    _, path = arm_log
    episode = read_rollout_log(path).episodes[0]
    n = episode.header.n_objects
    for obs in episode.sim.values():
        codes = set(np.unique(obs.segmentation).tolist())
        assert codes <= {keys.SEG_NONE, keys.SEG_TABLE, keys.SEG_ARM, *range(1, n + 1)}
        seen = ~np.isnan(obs.perceived).any(axis=1)
        for i in np.flatnonzero(seen):
            assert i + 1 in codes  # perceived objects are in the image
        errors = np.linalg.norm(obs.perceived[seen] - obs.truth[seen], axis=1)
        assert errors.max() < 0.01  # noise-free depth
        np.testing.assert_allclose(obs.truth, episode.steps[obs.step].poses, atol=0.012)  # belief ~ truth


def test_logged_colour_images_show_each_object_in_its_own_colour(arm_log):
    # The rgb8 image beside depth: where the segmentation shows object i, the colour is object i's
    # (pantry.sim.scene.object_colour, lit: the same hue, scaled), and the table is the table's.
    from pantry.sim.scene import WORK_COLOUR, object_colour

    cfg, path = arm_log
    obs = read_rollout_log(path).episodes[0].sim[0]
    assert obs.rgb.shape == (cfg.sim.camera.height, cfg.sim.camera.width, 3) and obs.rgb.dtype == np.uint8

    def hue(rgb) -> np.ndarray:
        rgb = np.asarray(rgb, float)[:3]
        return rgb / np.linalg.norm(rgb)

    checked = 0
    for i in range(3):
        pixels = obs.rgb[obs.segmentation == i + 1]
        if len(pixels) >= 20:
            assert hue(np.median(pixels, axis=0)) @ hue(object_colour(i)) > 0.97
            checked += 1
    assert checked >= 2
    table = obs.rgb[obs.segmentation == keys.SEG_TABLE]
    assert hue(np.median(table, axis=0)) @ hue(WORK_COLOUR) > 0.97


def test_the_gripper_path_runs_from_home_and_back_in_log_time(arm_log):
    _, path = arm_log
    episode = read_rollout_log(path).episodes[0]
    moved = [s.step for s in episode.steps if s.move is not None]
    assert moved
    for step in moved:
        grip = episode.sim[step].gripper
        assert len(grip) > 5
        assert grip[-1, 2] == pytest.approx(HOME_Z, abs=0.01)  # the move ends at home height
        assert grip[:, 2].min() < 0.25  # it went down to the table
    times = []
    with open(path, "rb") as handle:
        for _, _channel, message in make_reader(handle).iter_messages(topics=[keys.TOPIC_GRIPPER]):
            times.append(message.log_time)
    assert times == sorted(times) and len(set(times)) == len(times)
    step_ns = 1_000_000_000
    assert times[0] // step_ns == moved[0]  # the first move's poses lie in its step's second


def test_a_plain_rollout_registers_no_simulator_topic(tmp_path):
    out = tmp_path / "plain"
    cfg = to_schema(compose_config("rollout", ["n_objects=3", "episodes=1", f"out={out}", "progress=false"]))
    rollout(cfg)
    with open(out / keys.ROLLOUT_MCAP, "rb") as handle:
        topics = {c.topic for c in make_reader(handle).get_summary().channels.values()}
    assert not any(t.startswith("/pantry/sim") for t in topics)
    assert read_rollout_log(out / keys.ROLLOUT_MCAP).episodes[0].sim == {}


def test_replay_shows_camera_depth_segmentation_gripper_and_both_boxes(arm_log, tmp_path):
    _, path = arm_log
    episodes = read_rollout_log(path).episodes
    rrd = tmp_path / "sim.rrd"
    save_rrd(episodes, rrd)
    components: dict[str, set[str]] = {}
    for chunk in RrdReader(rrd).stream():
        names = set(chunk.to_record_batch().schema.names)
        components.setdefault(chunk.entity_path.lstrip("/"), set()).update(names)

    def has(entity: str, archetype: str) -> bool:
        return any(archetype in name for name in components.get(entity, ()))

    assert has(keys.ENTITY_CAMERA, "Pinhole") and has(keys.ENTITY_CAMERA, "Transform3D")
    assert has(keys.ENTITY_CAMERA_DEPTH, "DepthImage")
    assert has(keys.ENTITY_CAMERA_RGB, "Image")
    assert has(keys.ENTITY_CAMERA_SEGMENTATION, "SegmentationImage")
    assert has(keys.ENTITY_GRIPPER_PATH, "LineStrips3D")
    n = episodes[0].header.n_objects
    for i in range(n):
        assert has(f"{keys.ENTITY_TRUE}/{i}", "Boxes3D")
    assert any(has(f"{keys.ENTITY_PERCEIVED}/{i}", "Boxes3D") for i in range(n))


def test_the_camera_frame_hangs_off_the_world_by_a_foxglove_frame_transform(arm_log):
    """Decoded with protobuf from the schema the file itself carries (what Foxglove does): one
    world -> camera transform per observed step, at the camera's pose in the configured scene."""
    cfg, path = arm_log
    with open(path, "rb") as f:
        found = list(make_reader(f).iter_messages(topics=[keys.TOPIC_CAMERA_TF]))
    assert found
    schema, channel, _ = found[0]
    assert (schema.name, schema.encoding, channel.message_encoding) == (
        "foxglove.FrameTransform",
        "protobuf",
        "protobuf",
    )
    cls = message_class(schema)
    episode = read_rollout_log(path).episodes[0]  # the reader skips the protobuf topic
    assert len(found) == len(episode.sim)
    msg = cls.FromString(found[0][2].data)
    assert (msg.parent_frame_id, msg.child_frame_id) == (keys.SCENE_FRAME_ID, keys.CAMERA_FRAME_ID)
    np.testing.assert_allclose([msg.translation.x, msg.translation.y, msg.translation.z], cfg.sim.camera.eye)
    q = [msg.rotation.x, msg.rotation.y, msg.rotation.z, msg.rotation.w]
    np.testing.assert_allclose(q, episode.sim[0].camera_orientation)
    assert msg.timestamp.seconds * 10**9 + msg.timestamp.nanos == found[0][2].log_time


def test_camera_images_are_binary_foxglove_raw_images(arm_log):
    """Depth, segmentation and colour go as foxglove.RawImage in protobuf, the pixels as bytes
    (no base64): decoded with the file's own schema they are the images the reader returns."""
    cfg, path = arm_log
    topics = {keys.TOPIC_CAMERA_DEPTH: ("16UC1", 2), keys.TOPIC_CAMERA_SEGMENTATION: ("mono8", 1)}
    with open(path, "rb") as f:
        found = list(make_reader(f).iter_messages(topics=list(topics)))
    schema = found[0][0]
    assert (schema.name, schema.encoding, found[0][1].message_encoding) == (
        "foxglove.RawImage",
        "protobuf",
        "protobuf",
    )
    cls = message_class(schema)
    obs = read_rollout_log(path).episodes[0].sim[0]
    cam = cfg.sim.camera
    first = {}
    for _, channel, message in found:
        first.setdefault(channel.topic, cls.FromString(message.data))
    for topic, (encoding, itemsize) in topics.items():
        msg = first[topic]
        assert (msg.encoding, msg.width, msg.height, msg.frame_id) == (
            encoding,
            cam.width,
            cam.height,
            keys.CAMERA_FRAME_ID,
        )
        assert len(msg.data) == cam.width * cam.height * itemsize  # raw pixels, not base64 text
    assert first[keys.TOPIC_CAMERA_SEGMENTATION].data == obs.segmentation.tobytes()
    depth_mm = np.frombuffer(first[keys.TOPIC_CAMERA_DEPTH].data, "<u2").reshape(cam.height, cam.width)
    np.testing.assert_allclose(depth_mm / 1000.0, obs.depth, atol=1e-6)


LAYOUT = Path(__file__).parents[2] / "docs" / "foxglove" / "pantry-rollout.layout.json"


def layout_references(layout: dict) -> tuple[set[str], set[tuple[str, tuple[str, ...]]], set[str]]:
    """What the Foxglove layout names: (topics, (topic, field path) of plots and raw views, frames)."""
    topics: set[str] = set()
    paths: set[tuple[str, tuple[str, ...]]] = set()
    frames: set[str] = set()
    for panel, config in layout["configById"].items():
        kind = panel.split("!")[0]
        image = config.get("imageMode", {})
        topics |= {image[k] for k in ("imageTopic", "calibrationTopic") if k in image}
        topics |= set(config.get("topics", {}))
        topics |= {v["cameraInfoTopic"] for v in config.get("topics", {}).values() if "cameraInfoTopic" in v}
        frames |= {
            name.removeprefix("frame:") for name in config.get("transforms", {}) if name.startswith("frame:")
        }
        frames |= {config["followTf"]} if "followTf" in config else set()
        named = [p["value"] for p in config.get("paths", [])] if kind == "Plot" else []
        named += [config["topicPath"]] if "topicPath" in config else []
        for text in named:  # Foxglove's message path: the topic, then .field.field
            topic, *fields = text.split(".")
            topics.add(topic)
            paths.add((topic, tuple(fields)))
    return topics, paths, frames


def schema_has(schema: dict, fields: tuple[str, ...]) -> bool:
    """Whether a JSON Schema describes the field path (through nullable oneOf branches)."""
    if not fields:
        return True
    for branch in schema.get("oneOf", [schema]):
        properties = branch.get("properties", {})
        if fields[0] in properties and schema_has(properties[fields[0]], fields[1:]):
            return True
    return False


def test_the_foxglove_layout_names_only_topics_fields_and_frames_the_log_holds(arm_log):
    """Every topic the shipped layout shows is one a simulated rollout writes, every plotted or
    raw field is in that channel's schema as stored in the file, and the frames it follows are
    the ones the log's messages and FrameTransform carry: renaming any of them breaks this."""
    import json

    _, path = arm_log
    topics, paths, frames = layout_references(json.loads(LAYOUT.read_text()))
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channels = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
        logged_frames: set[str] = set()
        classes = {}
        for schema, channel, message in reader.iter_messages():
            if channel.message_encoding == "json":
                text = message.data.decode()
                logged_frames |= set(re.findall(r'"frame_id":"([^"]*)"', text))
                continue
            if schema.name not in classes:
                classes[schema.name] = message_class(schema)
            decoded = classes[schema.name].FromString(message.data)
            for field in ("frame_id", "parent_frame_id", "child_frame_id"):
                if hasattr(decoded, field):
                    logged_frames.add(getattr(decoded, field))
    # the layout's image, calibration, gripper and scene topics, and the plain ones
    assert {keys.TOPIC_CAMERA_RGB, keys.TOPIC_CAMERA_DEPTH, keys.TOPIC_GRIPPER, keys.TOPIC_SCENE} <= topics
    assert topics <= set(channels), f"the layout names topics the log lacks: {topics - set(channels)}"
    for topic, fields in paths:
        schema = channels[topic]
        assert schema.encoding == "jsonschema", topic  # plots and raw views read JSON fields here
        assert schema_has(json.loads(schema.data), fields), f"{topic} has no field {'.'.join(fields)}"
    assert frames == {keys.SCENE_FRAME_ID, keys.CAMERA_FRAME_ID}
    assert frames <= logged_frames
