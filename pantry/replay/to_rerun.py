"""Stream episodes to Rerun for finding mistakes: boxes green where the model agrees with the
expert and red where not, the chosen and the expert's move, probabilities, errors per step.

    rec = rr.RecordingStream(keys.RERUN_APP_ID); rec.spawn(default_blueprint=replay_blueprint())
    log_episodes(rec, read_rollout_log("runs/x/rollouts.mcap").episodes)

Timelines. Every row carries three: `tick`, a step counter over the whole replay
(episodes one after another; the blueprint scrubs it, so every episode is
reachable on one axis), `episode` (the episode number) and `step` (the step within
its episode; episodes overlap on it, so it reads best with one episode). Each
episode starts by clearing the previous one's objects, goals, arrow and curves,
so an episode with fewer objects shows none of the last one's.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr

from pantry import keys
from pantry.atomic import temporary_path
from pantry.expert.planner import choose_from
from pantry.replay.blueprint import replay_blueprint
from pantry.replay.columns import Rows
from pantry.rollout.logs.foxglove_scene import (
    GOAL_COLOR,
    ILLEGAL_COLOR,
    LABEL_COLORS,
    box_center,
    class_color,
    table_boxes,
)
from pantry.rollout.records import Episode, StepRecord, Table

# A file needs no low latency: rows of one entity gather into large chunks, so the per-chunk
# schema and index overhead is paid a few times per entity, not once every 8 ms of logging.
FILE_BATCHING = rr.ChunkBatcherConfig(flush_tick=3600.0, flush_num_bytes=64 * 2**20, flush_num_rows=2**20)


@dataclass
class ReplaySummary:
    """What a replay logged."""

    episodes: int
    steps: int


def _rgba8(color: tuple[float, ...]) -> list[int]:
    return [round(255 * c) for c in color]


def _log_table(rec: rr.RecordingStream, table: Table) -> None:
    paths = {"table": keys.ENTITY_TABLE, "staging": keys.ENTITY_STAGING}
    for name, center, size, color in table_boxes(table):
        box = rr.Boxes3D(centers=[center], half_sizes=[size / 2.0], colors=[_rgba8(color)], fill_mode="solid")
        rec.log(paths[name], box, static=True)  # the table never moves: no timeline, logged once


def _set_time(rec: rr.RecordingStream, tick: int, episode: int, step: int) -> None:
    rec.set_time(keys.TIMELINE_TICK, sequence=tick)
    rec.set_time(keys.TIMELINE_EPISODE, sequence=episode)
    rec.set_time(keys.TIMELINE_STEP, sequence=step)


def _move_text(episode: Episode, step: StepRecord) -> str:
    assert step.move is not None
    m = step.move
    x, y, z = m.dest
    text = (
        f"episode {step.episode} step {step.step}: object {m.node} "
        f"({episode.header.object_types[m.node]}) -> {keys.LABEL_NAMES[m.kind]} "
        f"at ({x:.3f}, {y:.3f}, {z:.3f})"
    )
    return text if step.legal else text + " ILLEGAL"


def _outcome_text(episode: Episode) -> tuple[str, str]:
    o = episode.outcome
    assert o is not None
    verdict = "solved" if o.success else f"failed ({o.reason.replace('_', ' ')})"
    text = (
        f"episode {o.episode}: {verdict} in {o.steps} steps "
        f"(expert {o.expert_steps}), {o.illegal_moves} illegal moves"
    )
    return text, rr.TextLogLevel.INFO if o.success else rr.TextLogLevel.WARN


CORRECT_COLOR = (0.15, 0.65, 0.30, 1.0)  # the model agrees with the expert
WRONG_COLOR = (0.85, 0.15, 0.15, 1.0)  # it does not: the objects to look at
EXPERT_COLOR = (0.10, 0.45, 0.95, 1.0)  # the expert's move, when it differs from the policy's


def _object_text(i: int, step: StepRecord, predicted: int | None) -> str:
    """The box label: index, the model's class and the expert's (the probabilities are in the
    hover: in the label they would change, and be logged again, at every step)."""
    expert = None if step.labels is None else keys.LABEL_NAMES[int(step.labels[i])]
    if predicted is None:
        return f"{i} {expert or '?'}"
    model = keys.LABEL_NAMES[predicted]
    mark = "" if expert is None else (" ✓" if model == expert else " ✗")
    return f"{i} model={model} expert={expert or '?'}{mark}"


class _Shown:
    """What the viewer shows of each object of the current episode, so that a step adds only
    what changed: a moved object's transform, a box whose colour or label changed, hover
    values that changed. Rerun shows the latest value of each component (latest-at), so
    every step still reads whole wherever the timeline is scrubbed to."""

    def __init__(self, n: int) -> None:
        self.centers: list[np.ndarray | None] = [None] * n
        self.look: list[tuple | None] = [None] * n
        self.hover: list[dict | None] = [None] * n


def _object_fields(step: StepRecord, i: int, guess: int | None, judged: bool) -> tuple:
    """(colour, label, hover) of object i in `step`."""
    if judged:
        color = CORRECT_COLOR if guess == int(step.labels[i]) else WRONG_COLOR
    else:
        classes = step.classes
        color = class_color(None if classes is None else int(classes[i]))
    hover: dict = {}
    if step.labels is not None:
        hover["expert"] = keys.LABEL_NAMES[int(step.labels[i])]
    if guess is not None:
        hover["model"] = keys.LABEL_NAMES[guess]
        hover |= {f"p_{name}": float(step.probs[i, c]) for c, name in enumerate(keys.LABEL_NAMES)}
    return tuple(_rgba8(color)), _object_text(i, step, guess), hover


def _log_objects(rows: Rows, episode: Episode, step: StepRecord, shown: _Shown) -> int:
    """Boxes coloured by correctness when the model predicted and the expert labelled
    (by class otherwise), each component only when it changed; returns the wrong predictions."""
    header = episode.header
    predicted = None if step.probs is None else np.argmax(step.probs, axis=1)
    judged = predicted is not None and step.labels is not None
    wrong = 0
    for i in range(header.n_objects):
        path = f"{keys.ENTITY_OBJECTS}/{i}"
        guess = None if predicted is None else int(predicted[i])
        wrong += judged and guess != int(step.labels[i])
        center = box_center(step.poses[i], header.sizes[i])
        if shown.centers[i] is None or not np.array_equal(center, shown.centers[i]):
            rows.add(path, rr.Transform3D, translation=center)  # the box moves as a whole
            shown.centers[i] = center
        color, label, hover = _object_fields(step, i, guess, judged)
        if shown.look[i] is None:  # the episode's first step: the whole box, at its transform
            rows.add(
                path, rr.Boxes3D, centers=np.zeros(3), half_sizes=header.sizes[i] / 2.0,
                colors=np.array(color, np.uint8), labels=label, fill_mode="solid",
            )  # fmt: skip
            rows.add(path, rr.AnyValues, object_type=header.object_types[i], **hover)
        else:
            if (color, label) != shown.look[i]:
                rows.add(path, rr.Boxes3D, colors=np.array(color, np.uint8), labels=label)
            if hover != shown.hover[i]:
                rows.add(path, rr.AnyValues, **hover)
        shown.look[i], shown.hover[i] = (color, label), hover
    return wrong


def _log_expert_move(rows: Rows, episode: Episode, step: StepRecord) -> int | None:
    """Mark the object the expert would move (its goal arrow for a target move); returns it."""
    header = episode.header
    if step.labels is None or not np.any((step.labels == keys.TARGET) | (step.labels == keys.INTERMEDIATE)):
        rows.clear(keys.ENTITY_EXPERT_MOVE, recursive=False)
        return None
    node, kind = choose_from(step.poses, header.goals, step.labels)
    if step.move is not None and step.move.node == node:  # same object: the policy's arrow says it
        rows.clear(keys.ENTITY_EXPERT_MOVE, recursive=False)
        return node
    tail = box_center(step.poses[node], header.sizes[node])
    color = np.array(_rgba8(EXPERT_COLOR), np.uint8)
    if kind == keys.TARGET:
        head = box_center(header.goals[node], header.sizes[node])
        rows.add(
            keys.ENTITY_EXPERT_MOVE, rr.Arrows3D, origins=tail, vectors=head - tail, colors=color,
            labels="expert", radii=0.003,
        )  # fmt: skip
    else:  # the intermediate pose is the expert's scan; the object is what matters
        top = tail + np.array([0.0, 0.0, header.sizes[node][2] / 2.0 + 0.02])
        rows.add(
            keys.ENTITY_EXPERT_MOVE, rr.Points3D, positions=top, colors=color,
            labels="expert: intermediate", radii=0.01,
        )  # fmt: skip
    return node


def _log_probs(rows: Rows, step: StepRecord, expert_node: int | None) -> None:
    if step.probs is None:
        return
    colors = {keys.ENTITY_PROBS_CHOSEN: CORRECT_COLOR, keys.ENTITY_PROBS_EXPERT: EXPERT_COLOR}
    for path, node in (
        (keys.ENTITY_PROBS_CHOSEN, None if step.move is None else step.move.node),
        (keys.ENTITY_PROBS_EXPERT, expert_node),
    ):
        if node is None:
            rows.clear(path, recursive=False)
        else:
            rows.add(
                path, rr.BarChart, values=step.probs[node], color=np.array(_rgba8(colors[path]), np.uint8)
            )


def _log_step(rows: Rows, episode: Episode, step: StepRecord, shown: _Shown) -> None:
    header = episode.header
    wrong = _log_objects(rows, episode, step, shown)
    if step.probs is not None and step.labels is not None:
        rows.add(f"{keys.ENTITY_ERRORS}/{header.episode}", rr.Scalars, scalars=float(wrong))
    if step.move is None:
        rows.clear(keys.ENTITY_MOVE, recursive=False)
    else:
        m = step.move
        tail = box_center(step.poses[m.node], header.sizes[m.node])
        head = box_center(m.dest, header.sizes[m.node])
        color = LABEL_COLORS[m.kind] if step.legal else ILLEGAL_COLOR
        rows.add(
            keys.ENTITY_MOVE, rr.Arrows3D, origins=tail, vectors=head - tail,
            colors=np.array(_rgba8(color), np.uint8), labels=f"chosen: {keys.LABEL_NAMES[m.kind]}", radii=0.004,
        )  # fmt: skip
        level = rr.TextLogLevel.INFO if step.legal else rr.TextLogLevel.WARN
        rows.add(keys.ENTITY_MOVE_LOG, rr.TextLog, text=_move_text(episode, step), level=level)
    expert_node = _log_expert_move(rows, episode, step)
    _log_probs(rows, step, expert_node)


def log_episode(rec: rr.RecordingStream, rows: Rows, episode: Episode, tick: int) -> int:
    """Add one episode's rows from `tick` on (a simulated one's camera goes to `rec` at once);
    returns the first tick after it."""
    header = episode.header
    rows.set_time(tick, header.episode, 0)
    for path in (
        keys.ENTITY_OBJECTS,
        keys.ENTITY_GOALS,
        keys.ENTITY_MOVE,
        keys.ENTITY_EXPERT_MOVE,
        keys.ENTITY_PROBS,
    ):
        rows.clear(path, recursive=True)
    for i in range(header.n_objects):
        rows.add(
            f"{keys.ENTITY_GOALS}/{i}", rr.Boxes3D, centers=box_center(header.goals[i], header.sizes[i]),
            half_sizes=header.sizes[i] / 2.0, colors=np.array(_rgba8(GOAL_COLOR), np.uint8),
            fill_mode="majorwireframe",  # faint outline: the goal must not hide the object
        )  # fmt: skip
    if episode.sim:  # a simulated rollout: camera, perception, gripper (pantry.replay.sim_view)
        from pantry.replay.sim_view import log_sim_episode_start

        _set_time(rec, tick, header.episode, 0)
        log_sim_episode_start(rec, header)
    text = f"episode {header.episode}: policy {header.policy}, {header.n_objects} objects, seed {header.seed}"
    rows.add(keys.ENTITY_MOVE_LOG, rr.TextLog, text=text, level=rr.TextLogLevel.DEBUG)
    last = -1
    shown = _Shown(header.n_objects)
    for step in episode.steps:
        # The step number, not the list position, places a state: gaps stay visible.
        last = step.step
        rows.set_time(tick + step.step, header.episode, step.step)
        _log_step(rows, episode, step, shown)
        if step.step in episode.sim:
            from pantry.replay.sim_view import log_sim_step

            _set_time(rec, tick + step.step, header.episode, step.step)
            log_sim_step(rec, header, episode.sim[step.step])
    end = tick + last + 1
    if episode.outcome is not None:
        rows.set_time(end, header.episode, last + 1)
        text, level = _outcome_text(episode)
        rows.add(keys.ENTITY_MOVE_LOG, rr.TextLog, text=text, level=level)
        end += 1
    return end


def log_episodes(rec: rr.RecordingStream, episodes: Iterable[Episode]) -> ReplaySummary:
    """Log episodes one after another on the `tick` timeline; the table once, static."""
    rec.log(keys.ENTITY_WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    tick = n_episodes = n_steps = 0
    table: Table | None = None
    rows = Rows()
    for episode in episodes:
        if table is None:
            # One rollout or dataset has one table config; the first episode's stands for all.
            table = episode.header.table
            _log_table(rec, table)
        tick = log_episode(rec, rows, episode, tick)
        n_episodes += 1
        n_steps += len(episode.steps)
    rows.send(rec)
    return ReplaySummary(episodes=n_episodes, steps=n_steps)


def save_rrd(episodes: Iterable[Episode], path: str | Path) -> ReplaySummary:
    """Write the episodes and the replay blueprint to an `.rrd` file, atomically."""
    episodes = list(episodes)
    rec = rr.RecordingStream(keys.RERUN_APP_ID, batcher_config=FILE_BATCHING)
    with temporary_path(path) as tmp:
        rec.save(tmp, default_blueprint=replay_blueprint(sim=any(e.sim for e in episodes)))
        summary = log_episodes(rec, episodes)
        rec.flush()
        rec.disconnect()  # closes the file sink: footer written before the rename
    return summary
