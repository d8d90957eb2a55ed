"""The MCAP episode log of a rollout: one file, every episode, readable even when cut short.

    with RolloutLogWriter("runs/x/rollouts.mcap", config_yaml=yaml, provenance=prov) as log:
        log.write_header(header); log.write_step(step); ...; log.write_outcome(outcome)
    read_rollout_log("runs/x/rollouts.mcap").episodes

Layout: the resolved config is the attachment `config.yaml`, the provenance the
metadata record `pantry`; then one zstd chunk per episode (a long episode is split
at step boundaries), so a file cut anywhere still holds every episode before the
cut. The writer keeps the checked steps of the episode in progress and encodes them
together when the chunk closes. Log times are a counter, not the clock (one second per step, episodes one
after another), so the same rollout gives the same bytes. The writer writes under a
temporary name and renames on close; a killed writer leaves that partial file,
which the reader recovers.
"""

from __future__ import annotations

import datetime
import functools
import json
import os
import time
import zlib
from collections.abc import Callable, Iterator
from collections.abc import Set as AbstractSet
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from mcap.decoder import DecoderFactory
from mcap.records import Attachment, Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from pantry import __version__, keys
from pantry.atomic import PARTIAL_TAG
from pantry.errors import PantryError
from pantry.rollout.logs import messages as msgs
from pantry.rollout.logs.foxglove_scene import SCENE_SCHEMA, SceneEncoder, json_bytes
from pantry.rollout.records import Episode, EpisodeHeader, Outcome, StepArrays, StepRecord
from pantry.sim import loop_log

STEP_NS = 1_000_000_000  # default: one step per second of log time, so Foxglove plays a step a second
CHUNK_BYTES = 1024 * 1024  # a chunk closes at the first step boundary past this size (mcap's default)

SCHEMAS: dict[str, tuple[str, dict[str, Any]]] = {  # topic -> (schema name, JSON Schema)
    keys.TOPIC_EPISODE: (keys.SCHEMA_EPISODE, msgs.EPISODE_SCHEMA),
    keys.TOPIC_STATE: (keys.SCHEMA_STATE, msgs.STATE_SCHEMA),
    keys.TOPIC_OUTCOME: (keys.SCHEMA_OUTCOME, msgs.OUTCOME_SCHEMA),
    keys.TOPIC_SCENE: (keys.SCHEMA_SCENE, SCENE_SCHEMA),
    keys.TOPIC_SCENE_GOALS: (keys.SCHEMA_SCENE, SCENE_SCHEMA),
}
FORMAT_1_STEP_TOPICS = (keys.TOPIC_PROBS_V1, keys.TOPIC_MOVE_V1)  # read, never written
SCENE_TOPICS = (keys.TOPIC_SCENE, keys.TOPIC_SCENE_GOALS)  # derived data for Foxglove: never decoded


LOG_START_MAX = 2**62  # ns since 1970 (the year 2116): MCAP times are uint64, the steps add to it


def resolve_log_start(value: str) -> int:
    """`log_start` as ns since 1970: "now" reads the wall clock, digits are ns, else ISO 8601."""
    text = str(value).strip()
    if text == "now":
        return time.time_ns()
    if text.isdigit():
        return _bounded(int(text), value)
    try:
        moment = datetime.datetime.fromisoformat(text)
    except ValueError:
        raise PantryError(
            f"log_start must be now, nanoseconds since 1970 or an ISO 8601 time, got {value!r}"
        ) from None
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=datetime.timezone.utc)
    return _bounded(round(moment.timestamp() * 1e6) * 1000, value)


def _bounded(ns: int, value: str) -> int:
    if not 0 <= ns <= LOG_START_MAX:
        raise PantryError(f"log_start must lie between 1970 and 2116 (0..{LOG_START_MAX} ns), got {value!r}")
    return ns


_json_bytes = json_bytes


@functools.cache
def _schema_bytes(topic: str) -> bytes:
    """The JSON Schema of `topic`'s messages as the log stores it (Foxglove's SceneUpdate is 21 KB: once a process)."""
    _, schema = (SCHEMAS | loop_log.SIM_SCHEMAS)[topic]
    return _json_bytes(schema)


class _PythonMcap:
    """The pure-Python writer of the `mcap` package (the reference the Rust writer was measured against)."""

    def __init__(self, path: Path) -> None:
        self._file = open(path, "wb")  # noqa: SIM115 (closed by finish)
        # Chunks are closed by us, at step boundaries, so the library limit is out of the way.
        self._writer = Writer(self._file, chunk_size=1 << 40, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"pantry {__version__}; {LIBRARY_IDENTIFIER}")

    def attach(self, name: str, media_type: str, data: bytes) -> None:
        self._writer.add_attachment(create_time=0, log_time=0, name=name, media_type=media_type, data=data)

    def metadata(self, name: str, values: dict[str, str]) -> None:
        self._writer.add_metadata(name, values)

    def channel(self, topic: str, schema_name: str, schema: bytes) -> Callable[[bytes, int], None]:
        writer = self._writer
        schema_id = writer.register_schema(name=schema_name, encoding=SchemaEncoding.JSONSchema, data=schema)
        channel_id = writer.register_channel(
            topic=topic, message_encoding=MessageEncoding.JSON, schema_id=schema_id
        )

        def log(data: bytes, time_ns: int) -> None:
            writer.add_message(channel_id, log_time=time_ns, data=data, publish_time=time_ns)

        return log

    def protobuf_channel(self, topic: str, schema_name: str, schema: bytes) -> Callable[[bytes, int], None]:
        writer = self._writer
        schema_id = writer.register_schema(name=schema_name, encoding="protobuf", data=schema)
        channel_id = writer.register_channel(topic=topic, message_encoding="protobuf", schema_id=schema_id)

        def log(data: bytes, time_ns: int) -> None:
            writer.add_message(channel_id, log_time=time_ns, data=data, publish_time=time_ns)

        return log

    def flush(self) -> None:
        self._writer.flush()

    def finish(self) -> None:
        self._writer.finish()  # closes the chunk in progress and writes the summary
        self._file.close()


class _RustMcap:
    """foxglove-sdk's MCAP writer (Rust): a message costs about a quarter of the Python writer's.

    Its own context, so that channels of two logs written in one process never mix;
    chunks close only when we flush, and zstd runs on this thread (no worker threads:
    the bytes and the CPU accounting stay those of one writer).
    """

    def __init__(self, path: Path) -> None:
        import foxglove  # 50 MB of native code, loaded only when a log is written
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions

        self._foxglove = foxglove
        self._context = foxglove.Context()
        options = MCAPWriteOptions(
            compression=MCAPCompression.Zstd,
            compression_level=1,  # a third less flush time than zstd's default (3) on these logs, the same size
            profile="",
            chunk_size=None,
            compression_threads=0,
        )
        self._writer = foxglove.open_mcap(
            path, allow_overwrite=True, context=self._context, writer_options=options
        )

    def attach(self, name: str, media_type: str, data: bytes) -> None:
        self._writer.attach(log_time=0, create_time=0, name=name, media_type=media_type, data=data)

    def metadata(self, name: str, values: dict[str, str]) -> None:
        self._writer.write_metadata(name, values)

    def channel(self, topic: str, schema_name: str, schema: bytes) -> Callable[[bytes, int], None]:
        fox = self._foxglove
        described = fox.Schema(name=schema_name, encoding=SchemaEncoding.JSONSchema, data=schema)
        channel = fox.Channel(
            topic, message_encoding=MessageEncoding.JSON, schema=described, context=self._context
        )
        return channel.base.log  # the native call (data, log time); Channel.log only adds type checks

    def protobuf_channel(self, topic: str, schema_name: str, schema: bytes) -> Callable[[bytes, int], None]:
        fox = self._foxglove
        described = fox.Schema(name=schema_name, encoding="protobuf", data=schema)
        channel = fox.Channel(topic, message_encoding="protobuf", schema=described, context=self._context)
        return channel.base.log

    def flush(self) -> None:
        self._writer.flush()

    def finish(self) -> None:
        self._writer.close()


MCAP_WRITERS = {"rust": _RustMcap, "python": _PythonMcap}


class RolloutLogWriter:
    """Writes episodes to one MCAP file; use as a context manager.

    Args:
        path: the finished log's name; until the block ends the data lives in
            `.<name>.partial-<pid>` beside it.
        config_yaml: the resolved config, stored as the attachment `config.yaml`.
        provenance: str -> str facts (git commit, checkpoint, versions), stored as the
            metadata record `pantry`.
        start_ns: log time of the first step, ns since 1970 (see `resolve_log_start`).
        step_ns: log time from one step to the next.
        sim: register the simulator's topics (pantry.sim.loop_log); a plain
            rollout's log leaves them out and keeps its bytes.
        scene_text: a text label over each object in the Foxglove scene (its class,
            the expert's, the probabilities); off, a step's scene is a third of the bytes.

    Call `write_header`, then `write_step` per state in step order, then
    `write_outcome`, for each episode.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        config_yaml: str,
        provenance: dict[str, str],
        start_ns: int = 0,
        step_ns: int = STEP_NS,
        mcap_writer: str = "rust",
        sim: bool = False,
        scene_text: bool = False,
    ) -> None:
        self.path = Path(path)
        self._backend = MCAP_WRITERS[mcap_writer]
        self._sim = sim  # a simulated rollout: the camera, perception and gripper topics too
        self._start_ns, self._step_ns = int(start_ns), int(step_ns)
        bad = {k: v for k, v in provenance.items() if not isinstance(v, str)}
        if bad:
            raise ValueError(f"provenance values must be strings, got {bad!r}")
        self._config_yaml = config_yaml
        self._provenance = dict(provenance)
        self._tmp = self.path.with_name(f".{self.path.name}{PARTIAL_TAG}{os.getpid()}")
        self._writer: _RustMcap | _PythonMcap | None = None
        self._channels: dict[str, Callable[[bytes, int], None]] = {}
        self._header: EpisodeHeader | None = None
        self._episodes: set[int] = set()
        self._start_tick = 0  # log-time tick of the current episode's step 0
        self._next_tick = 0  # first tick free for the next episode
        self._last_step = -1
        self._chunk_bytes = 0
        self._pending: list[tuple[int, StepRecord]] = []  # (tick, step) checked, not yet encoded
        self._header_pending = False  # the current header is checked, not yet encoded
        self._shown: AbstractSet[str] = frozenset()
        self._scenes = SceneEncoder(text=scene_text)

    def __enter__(self) -> RolloutLogWriter:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            writer = self._backend(self._tmp)
        except OSError as err:
            raise PantryError(f"cannot write {str(self.path)!r}: {err.strerror or err}") from None
        # Config and provenance first: a file cut anywhere after its first bytes keeps them.
        writer.attach(keys.LOG_CONFIG_ATTACHMENT, "application/yaml", self._config_yaml.encode())
        writer.metadata(keys.LOG_METADATA, self._provenance)
        writer.metadata(keys.LOG_FORMAT_METADATA, {"format_version": str(keys.LOG_FORMAT_VERSION)})
        topics = SCHEMAS | (loop_log.SIM_SCHEMAS if self._sim else {})
        for topic, (name, _) in topics.items():
            if topic not in loop_log.BINARY_TOPICS:
                self._channels[topic] = writer.channel(topic, name, _schema_bytes(topic))
        if self._sim:
            image = loop_log.raw_image_schema()
            for topic in sorted(loop_log.BINARY_TOPICS):
                self._channels[topic] = writer.protobuf_channel(
                    topic, image.name, image.data
                )  # foxglove.FrameTransform world -> camera: the image sits in the 3-D panel
            schema = loop_log.frame_transform_schema()
            self._channels[keys.TOPIC_CAMERA_TF] = writer.protobuf_channel(
                keys.TOPIC_CAMERA_TF, schema.name, schema.data
            )
        self._writer = writer
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._writer is None:
            return
        try:
            self._write_pending()  # the steps of an unfinished episode, as far as they got
        finally:
            self._writer.finish()  # closes the chunk in progress and writes the summary
            self._writer = None
        if exc_type is None:
            os.replace(self._tmp, self.path)
        # On an exception the complete-but-unfinished log stays under its partial name:
        # it is the evidence of what went wrong and must not look like a finished run.

    def _add(self, topic: str, tick: int, obj: Any) -> None:
        self._add_bytes(topic, tick, _json_bytes(obj))

    def _require_open(self) -> None:
        if self._writer is None:
            raise RuntimeError("RolloutLogWriter is not open; use it in a `with` block")

    def _add_bytes(self, topic: str, tick: int, data: bytes, time_ns: int | None = None) -> None:
        self._require_open()
        self._channels[topic](data, self._time_ns(tick) if time_ns is None else time_ns)
        self._chunk_bytes += len(data)

    def _time_ns(self, tick: int) -> int:
        return self._start_ns + tick * self._step_ns

    def _close_chunk(self) -> None:
        assert self._writer is not None
        self._writer.flush()
        self._chunk_bytes = 0

    def write_header(self, header: EpisodeHeader) -> None:
        """Start an episode; its steps and outcome follow."""
        self._require_open()
        if header.episode in self._episodes:
            raise ValueError(f"episode {header.episode} was already written to {self.path}")
        self._write_pending()
        if self._chunk_bytes:
            self._close_chunk()  # the previous episode had no outcome: keep chunks per episode
        self._episodes.add(header.episode)
        self._header = header
        self._start_tick = self._next_tick
        self._last_step = -1
        self._header_pending = True
        if self._sim:
            self._write_pending()

    def write_step(self, step: StepRecord) -> None:
        """Log one state: poses (and labels), probabilities if any, the move if any, the scene.

        A plain rollout's steps are checked here and encoded when the episode ends
        (`write_outcome`, the next header, or the end of the block), all in one go:
        the chunk of an episode reaches the file only when it closes anyway, and the
        encoding then runs with its code and caches warm instead of between the
        planner's steps (a third of the cost). A simulated step is written at once,
        before the robot's observations of it.
        """
        header = self._header  # `_current`, inline: this runs once per step of the rollout
        if header is None or header.episode != step.episode or self._writer is None:
            self._require_open()
            header = self._current(step.episode)
        if step.step <= self._last_step:
            raise ValueError(
                f"step {step.step} of episode {step.episode} is not after step {self._last_step}"
            )
        if step.poses.shape[0] != header.n_objects:
            raise ValueError(
                f"step {step.step} has {step.poses.shape[0]} poses, "
                f"episode {step.episode} has {header.n_objects} objects"
            )
        self._last_step = step.step
        tick = self._start_tick + step.step
        self._next_tick = tick + 1
        self._pending.append((tick, step))
        if self._sim:
            self._write_pending()

    def _write_pending(self) -> None:
        """Encode and log the header and steps checked since the last call, in order."""
        if self._header is None:
            return
        header, channels = self._header, self._channels
        if self._header_pending:
            self._header_pending = False
            self._add(keys.TOPIC_EPISODE, self._start_tick, msgs.to_episode(header))
            goals = self._scenes.encode_goals(header, self._time_ns(self._start_tick))
            self._add_bytes(keys.TOPIC_SCENE_GOALS, self._start_tick, goals)
        state, scene = channels[keys.TOPIC_STATE], channels[keys.TOPIC_SCENE]
        times = [self._time_ns(tick) for tick, _ in self._pending]
        steps = [step for _, step in self._pending]
        # The scene is most of a step's bytes: the encoder reuses what did not change.
        arrays = StepArrays.of(steps)  # stacked once for both encoders
        scenes, self._shown = self._scenes.encode_steps(header, steps, times, self._shown, arrays)
        for data, time_ns, scene_data in zip(msgs.state_texts(steps, arrays), times, scenes, strict=True):
            if self._sim and self._chunk_bytes > CHUNK_BYTES:
                self._close_chunk()  # a simulated step's images follow its state: close before, not after
            state(data, time_ns)
            scene(scene_data, time_ns)
            self._chunk_bytes += len(data) + len(scene_data)
            if not self._sim and self._chunk_bytes > CHUNK_BYTES:
                self._close_chunk()
        self._pending.clear()

    def write_observation(self, obs: loop_log.SimObservation) -> None:
        """Log what the simulated robot saw at the step just written (`write_step` first)."""
        self._current(obs.episode)
        self._write_pending()
        if obs.step != self._last_step:
            raise ValueError(
                f"observation of step {obs.step}, but the last step written is {self._last_step}"
            )
        tick = self._start_tick + obs.step
        time_ns = self._time_ns(tick)
        self._add(keys.TOPIC_SIM_PERCEPTION, tick, loop_log.to_perception(obs))
        if obs.camera_position is not None:
            self._add_bytes(keys.TOPIC_CAMERA_TF, tick, loop_log.camera_transform(obs, time_ns))
        if obs.K is not None:
            self._add(keys.TOPIC_CAMERA_CALIBRATION, tick, loop_log.to_calibration(obs, time_ns))
        if obs.depth is not None:
            depth = loop_log.depth_millimetres(obs.depth)
            self._add_bytes(keys.TOPIC_CAMERA_DEPTH, tick, loop_log.encode_raw_image(depth, "16UC1", time_ns))
        if obs.segmentation is not None:
            seg = np.asarray(obs.segmentation, np.uint8)
            self._add_bytes(
                keys.TOPIC_CAMERA_SEGMENTATION, tick, loop_log.encode_raw_image(seg, "mono8", time_ns)
            )
        if obs.rgb is not None:
            rgb = np.asarray(obs.rgb, np.uint8)
            self._add_bytes(keys.TOPIC_CAMERA_RGB, tick, loop_log.encode_raw_image(rgb, "rgb8", time_ns))

    def write_gripper(self, episode: int, step: int, positions: np.ndarray, orientations: np.ndarray) -> None:
        """Log the hand's poses along the move of `step`, spread over the time up to the next step."""
        self._current(episode)
        self._write_pending()
        if step != self._last_step:
            raise ValueError(f"gripper path of step {step}, but the last step written is {self._last_step}")
        tick = self._start_tick + step
        rows = np.arange(0, len(positions), loop_log.GRIPPER_EVERY)
        if len(positions) and rows[-1] != len(positions) - 1:
            rows = np.append(rows, len(positions) - 1)  # the end of the move, always
        for k, row in enumerate(rows):
            time_ns = self._time_ns(tick) + (k * self._step_ns) // max(len(rows), 1)
            message = loop_log.to_pose(positions[row], orientations[row], time_ns)
            self._add_bytes(keys.TOPIC_GRIPPER, tick, _json_bytes(message), time_ns)

    def write_outcome(self, outcome: Outcome) -> None:
        """End the episode: log its outcome and close its chunk."""
        self._current(outcome.episode)
        self._write_pending()
        tick = self._start_tick + self._last_step + 1
        self._add(keys.TOPIC_OUTCOME, tick, msgs.to_outcome(outcome))
        self._next_tick = tick + 1
        self._header = None
        self._close_chunk()

    def _current(self, episode: int) -> EpisodeHeader:
        if self._header is None or self._header.episode != episode:
            raise ValueError(f"episode {episode} has no open header (write_header first)")
        return self._header


# --- reading ----------------------------------------------------------------------


class JsonDecoderFactory(DecoderFactory):
    """Decodes `json` messages; mcap-python ships decoders for ROS and protobuf only."""

    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Callable[[bytes], Any] | None:
        if message_encoding != MessageEncoding.JSON:
            return None
        return lambda data: json.loads(data)


@dataclass
class RolloutLog:
    """Everything read back from a rollout log."""

    episodes: list[Episode]
    config_yaml: str | None
    provenance: dict[str, str]
    messages: int  # messages recovered, all topics
    truncated: bool  # the file ended before its footer: only complete chunks were read


@dataclass
class _Scan:
    """One pass over a log's records; fills in what it saw while yielding episodes."""

    path: Path
    config_yaml: str | None = None
    provenance: dict[str, str] = field(default_factory=dict)
    messages: int = 0
    truncated: bool = False
    format_version: str | None = None

    def episodes(self) -> Iterator[Episode]:
        """The episodes in file order, each yielded once it is complete or the file ends."""
        current: Episode | None = None
        seen: set[int] = set()
        for topic, msg in self._messages():
            if topic in loop_log.SIM_SCHEMAS:
                if current is None:
                    raise PantryError(f"{self.path}: a {topic} message does not follow its episode's header")
                self._parse(topic, loop_log.absorb, current.sim, current.header.episode, topic, msg)
                continue
            if topic == keys.TOPIC_EPISODE:
                if current is not None:
                    yield current
                header = self._parse(topic, msgs.episode_from, msg)
                if header.episode in seen:
                    raise PantryError(f"{self.path}: episode {header.episode} appears twice")
                seen.add(header.episode)
                current = Episode(header=header)
                continue
            if current is None or msg.get("episode") != current.header.episode:
                raise PantryError(f"{self.path}: a {topic} message does not follow its episode's header")
            if topic == keys.TOPIC_OUTCOME:
                current.outcome = self._parse(topic, msgs.outcome_from, msg)
                yield current
                current = None
            elif topic == keys.TOPIC_STATE:
                if self.format_version == "1":  # its probabilities and move follow as messages of their own
                    msg = {"probs": None, "move": None, **msg}
                current.steps.append(self._parse(topic, msgs.step_from, msg))
            elif topic in FORMAT_1_STEP_TOPICS:  # a format-1 log: this goes into the step it follows
                if not current.steps or current.steps[-1].step != msg.get("step"):
                    raise PantryError(f"{self.path}: a {topic} message does not follow its step's state")
                current.steps[-1] = self._parse(topic, msgs.merge_format_1, current.steps[-1], topic, msg)
        if current is not None:
            yield current

    def _parse(self, topic: str, fn: Callable[..., Any], *args: Any) -> Any:
        try:
            return fn(*args)
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise PantryError(f"{self.path}: malformed {topic} message ({err})") from None

    def _messages(self) -> Iterator[tuple[str, Any]]:
        """(topic, decoded message) of pantry's topics, in file order."""
        decoders = JsonDecoderFactory()
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        pantry_log = False
        for record in self._records():
            if isinstance(record, Attachment) and record.name == keys.LOG_CONFIG_ATTACHMENT:
                self.config_yaml = record.data.decode("utf-8", errors="replace")
            elif isinstance(record, Metadata) and record.name == keys.LOG_METADATA:
                self.provenance = dict(record.metadata)
            elif isinstance(record, Metadata) and record.name == keys.LOG_FORMAT_METADATA:
                self.format_version = record.metadata.get("format_version")
                if self.format_version not in keys.READABLE_LOG_FORMATS:
                    raise PantryError(
                        f"{self.path}: rollout log format version {self.format_version!r}, "
                        f"this pantry reads versions {', '.join(keys.READABLE_LOG_FORMATS)}"
                    )
            elif isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
                schema = schemas.get(record.schema_id)
                if record.topic == keys.TOPIC_EPISODE and schema is not None:
                    pantry_log = pantry_log or schema.name == keys.SCHEMA_EPISODE
            elif isinstance(record, Message):
                channel = channels.get(record.channel_id)
                if not pantry_log or channel is None:
                    raise self._not_pantry()
                known = (
                    channel.topic in SCHEMAS
                    or channel.topic in loop_log.SIM_SCHEMAS
                    or (self.format_version == "1" and channel.topic in FORMAT_1_STEP_TOPICS)
                )
                if not known or channel.topic in SCENE_TOPICS:
                    self.messages += 1  # counted, but the scene is derived data: not decoded
                    continue
                schema = schemas.get(channel.schema_id)
                decode = decoders.decoder_for(channel.message_encoding, schema)
                if (
                    channel.message_encoding == "protobuf"
                    and channel.topic in loop_log.BINARY_TOPICS
                    and schema
                ):
                    decode = functools.partial(loop_log.decode_raw_image, schema.data)
                if decode is None:
                    raise PantryError(
                        f"{self.path}: topic {channel.topic} has encoding "
                        f"{channel.message_encoding!r}, expected 'json'"
                    )
                try:
                    decoded = decode(record.data)
                except ValueError as err:
                    raise PantryError(f"{self.path}: undecodable {channel.topic} message ({err})") from None
                if not isinstance(decoded, dict):
                    raise PantryError(f"{self.path}: a {channel.topic} message is not an object")
                self.messages += 1
                yield channel.topic, decoded
        if not pantry_log:
            if self.truncated and self.format_version is not None:
                raise PantryError(
                    f"{self.path}: truncated before its first complete chunk; no episode to recover"
                )
            if self.truncated:
                raise PantryError(
                    f"{self.path}: an MCAP file cut short before any pantry record; nothing to read"
                )
            raise self._not_pantry()

    def _not_pantry(self) -> PantryError:
        return PantryError(
            f"{self.path}: not a pantry rollout log "
            f"(no {keys.TOPIC_EPISODE} channel with schema {keys.SCHEMA_EPISODE})"
        )

    def _records(self) -> Iterator[Any]:
        """The file's records, ending quietly (truncated = True) at the first unreadable byte."""
        if not self.path.is_file():
            what = "is a folder, not a file" if self.path.is_dir() else "no such file"
            raise PantryError(f"{self.path}: {what}")
        with open(self.path, "rb") as handle:
            records = StreamReader(handle, validate_crcs=True).records
            try:
                first = next(records)
            except Exception:  # bad magic, empty file, garbage: all mean "not MCAP"
                raise PantryError(f"{self.path}: not an MCAP file") from None
            if not isinstance(first, Header):
                raise PantryError(f"{self.path}: not an MCAP file (no header record)")
            ended = False
            while True:
                try:
                    record = next(records)
                except StopIteration:
                    break
                # A cut file fails in many ways (short read, bad zstd frame, CRC, struct
                # error, absurd length); each means the same: nothing after this is whole.
                except Exception as err:
                    if _ends_whole(self.path):
                        # A cut file has no footer; this one has, so the damage is inside it:
                        # report it rather than pass off the rest as "truncated".
                        text = str(err).strip().splitlines()
                        raise PantryError(
                            f"{self.path}: corrupt: a record near byte {handle.tell()} fails to read "
                            f"({text[0] if text else type(err).__name__}) although the file ends with "
                            "a valid footer; it was damaged, not cut short"
                        ) from None
                    break
                if isinstance(record, Footer):
                    ended = True
                yield record
            self.truncated = not ended
            if ended and not _summary_crc_ok(self.path):
                raise PantryError(
                    f"{self.path}: corrupt: its summary section fails the footer's CRC; "
                    "it was damaged, not cut short"
                )


MCAP_MAGIC = b"\x89MCAP0\r\n"
FOOTER_BYTES = 1 + 8 + 20  # opcode, record length, (summary start, summary offset start, crc)


def _ends_whole(path: Path) -> bool:
    """True when `path` ends as a finished MCAP file does: a footer record, then the magic."""
    size = path.stat().st_size
    if size < len(MCAP_MAGIC) * 2 + FOOTER_BYTES:
        return False
    with open(path, "rb") as handle:
        handle.seek(size - len(MCAP_MAGIC) - FOOTER_BYTES)
        tail = handle.read()
    footer, magic = tail[:FOOTER_BYTES], tail[FOOTER_BYTES:]
    return magic == MCAP_MAGIC and footer[0] == 0x02 and int.from_bytes(footer[1:9], "little") == 20


def _summary_crc_ok(path: Path) -> bool:
    """The footer's CRC over the summary section (and the footer's own offsets) holds."""
    data = path.read_bytes()
    footer = data[-len(MCAP_MAGIC) - FOOTER_BYTES : -len(MCAP_MAGIC)]
    start = int.from_bytes(footer[9:17], "little")
    crc = int.from_bytes(footer[25:29], "little")
    if start == 0 or crc == 0:  # no summary, or a writer that left the CRC out
        return True
    return zlib.crc32(data[start : len(data) - len(MCAP_MAGIC) - 4]) == crc


def iter_episodes(path: str | Path) -> Iterator[Episode]:
    """The episodes of a rollout log, one at a time (a truncated file yields what it holds)."""
    yield from _Scan(Path(path)).episodes()


def read_rollout_log(path: str | Path) -> RolloutLog:
    """Read a whole rollout log; a truncated one gives every episode of its complete chunks."""
    scan = _Scan(Path(path))
    episodes = list(scan.episodes())
    return RolloutLog(
        episodes=episodes,
        config_yaml=scan.config_yaml,
        provenance=scan.provenance,
        messages=scan.messages,
        truncated=scan.truncated,
    )
