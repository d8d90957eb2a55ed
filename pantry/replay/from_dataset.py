"""Turn a pantry dataset folder (DESIGN.md section 4) into the expert's episodes, for replay.

A dataset holds the states before each expert move. When applying an episode's
last move solves the scene, the solved state is appended as a final step (no
move, every object labelled `leave`) with a `solved` outcome; the cut last
episode of a dataset keeps no outcome.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from pantry import keys
from pantry.config import WorldConfig
from pantry.errors import PantryError
from pantry.rollout.records import Episode, EpisodeHeader, Move, Outcome, StepRecord, Table

DEFAULT_TABLE = {"width": 0.8, "depth": 0.6, "staging_depth": 0.3}  # DESIGN.md section 2
AT_GOAL_TOL = 1e-6  # DESIGN.md section 2, "at goal"


def _table(info: dict[str, Any]) -> Table:
    """The table the dataset was generated on, grown for its object count (world=table_large)."""
    config = info.get("config") if isinstance(info.get("config"), dict) else {}
    world = config.get("world") if isinstance(config.get("world"), dict) else {}
    dims = {name: float(world.get(name, fallback)) for name, fallback in DEFAULT_TABLE.items()}
    # The generator sampled on `sized_for(n_objects)`; drawing the configured table instead
    # would put a grown scene's objects off its edges.
    grow_from = int(world.get("grow_from", 0) or 0)
    sized = WorldConfig(**dims, grow_from=grow_from).sized_for(int(config.get("n_objects", 0) or 0))
    return Table(width=sized.width, depth=sized.depth, staging_depth=sized.staging_depth)


def _columns(table: pa.Table, names: tuple[str, ...]) -> np.ndarray:
    return np.stack([table.column(n).to_numpy() for n in names], axis=1).astype(np.float64)


def episodes_from_dataset(path: str | Path) -> list[Episode]:
    """The expert's episodes of a dataset folder, in episode order."""
    from pantry.dataset.reader import read_tables  # dataset -> replay, never the reverse

    nodes, graphs, info = read_tables(path)
    nodes = nodes.sort_by([(keys.GRAPH_ID, "ascending"), (keys.NODE, "ascending")])
    graphs = graphs.sort_by([(keys.EPISODE_ID, "ascending"), (keys.STEP, "ascending")])
    table, seed = _table(info), int(info.get("seed", 0) or 0)

    node_graph = nodes.column(keys.GRAPH_ID).to_numpy()
    pos, goal, size = (_columns(nodes, cols) for cols in (keys.POS, keys.GOAL, keys.SIZE))
    labels = nodes.column(keys.LABEL).to_numpy().astype(np.int8)
    types = nodes.column(keys.OBJECT_TYPE).to_pylist()
    g = {
        name: graphs.column(name).to_numpy()
        for name in (keys.GRAPH_ID, keys.EPISODE_ID, keys.STEP, keys.ACTION_NODE, keys.ACTION_KIND)
    }
    dest = _columns(graphs, keys.DEST)

    episodes: list[Episode] = []
    for row in range(graphs.num_rows):
        graph_id = g[keys.GRAPH_ID][row]
        lo = int(np.searchsorted(node_graph, graph_id, side="left"))
        hi = int(np.searchsorted(node_graph, graph_id, side="right"))
        episode_id, step = int(g[keys.EPISODE_ID][row]), int(g[keys.STEP][row])
        if hi == lo:
            raise PantryError(f"{path}: graph {graph_id} has no rows in {keys.NODES_FILE}")
        if not episodes or episodes[-1].header.episode != episode_id:
            episodes.append(
                Episode(
                    header=EpisodeHeader(
                        episode=episode_id,
                        seed=seed,
                        n_objects=hi - lo,
                        policy="expert",
                        object_types=types[lo:hi],
                        sizes=size[lo:hi],
                        start=pos[lo:hi],
                        goals=goal[lo:hi],
                        table=table,
                    )
                )
            )
        if hi - lo != episodes[-1].header.n_objects:
            raise PantryError(
                f"{path}: episode {episode_id} has {hi - lo} objects at step {step}, "
                f"{episodes[-1].header.n_objects} at its first step"
            )
        move = Move(int(g[keys.ACTION_NODE][row]), int(g[keys.ACTION_KIND][row]), dest[row])
        episodes[-1].steps.append(
            StepRecord(
                episode=episode_id,
                step=step,
                poses=pos[lo:hi],
                labels=labels[lo:hi],
                move=move,
            )
        )
    for episode in episodes:
        _close(episode)
    return episodes


def _close(episode: Episode) -> None:
    """Append the solved state and the outcome when the last move solves the scene."""
    last = episode.steps[-1]
    assert last.move is not None
    poses = last.poses.copy()
    poses[last.move.node] = last.move.dest
    if not np.all(np.abs(poses - episode.header.goals) <= AT_GOAL_TOL):
        return  # the dataset was cut inside this episode
    n = episode.header.n_objects
    episode.steps.append(
        StepRecord(
            episode=episode.header.episode,
            step=last.step + 1,
            poses=poses,
            labels=np.full(n, keys.LEAVE, dtype=np.int8),  # solved: nothing has to move
        )
    )
    moves = len(episode.steps) - 1
    episode.outcome = Outcome(
        episode=episode.header.episode,
        success=True,
        steps=moves,
        expert_steps=moves,
        illegal_moves=0,
        reason="solved",
    )
