"""Scenes and expert episodes into the Parquet dataset of DESIGN.md section 4."""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from tqdm import tqdm

from pantry import __version__, keys
from pantry.config import GenerateConfig
from pantry.dataset.card import dataset_card
from pantry.dataset.features import GRAPH_FEATURES, NODE_FEATURES, column_stats, features_json
from pantry.dataset.reader import read_info
from pantry.dataset.schema import GRAPHS_SCHEMA, GRAPHS_SORTING, NODES_SCHEMA, NODES_SORTING, with_version
from pantry.errors import PantryError
from pantry.expert import NoIntermediatePose, solve
from pantry.outputs import check_out, commit_output, strict_json
from pantry.world import sample_scene

MIN_SCENES_FOR_DROP_CHECK = 20  # judge the drop rate early only once it means something


@dataclass
class GenerationStats:
    scenes_sampled: int = 0
    scenes_dropped: int = 0
    episode_lengths: list[int] = field(default_factory=list)  # every solved episode, cut or not


def generate_tables(
    cfg: GenerateConfig, progress: bool = False
) -> tuple[pa.Table, pa.Table, GenerationStats]:
    """Sample scenes, solve them with the expert, and return (nodes, graphs) tables.

    Exactly `cfg.n_graphs` states; the last episode is cut to fit. Scenes where the
    expert finds no intermediate pose are dropped and counted; dropping more than
    `cfg.max_drop_fraction` of them means the table is too crowded.
    """
    rng = np.random.default_rng(cfg.seed)
    n, total = cfg.n_objects, cfg.n_graphs
    nodes = {
        name: np.empty(total * n, dtype=NODES_SCHEMA.field(name).type.to_pandas_dtype())
        for name in NODES_SCHEMA.names
        if name != keys.OBJECT_TYPE
    }
    object_types: list[str] = []
    graphs = {
        name: np.empty(total, dtype=GRAPHS_SCHEMA.field(name).type.to_pandas_dtype())
        for name in GRAPHS_SCHEMA.names
    }
    stats = GenerationStats()
    graph = 0
    with tqdm(total=total, desc=f"generate n={n}", unit="graph", disable=not progress, leave=False) as bar:
        while graph < total:
            scene = sample_scene(rng, n, cfg.world)
            stats.scenes_sampled += 1
            try:
                steps = solve(scene, cfg.expert.intermediate, cfg.expert.grid_step)
            except NoIntermediatePose:
                stats.scenes_dropped += 1
                _check_drop_rate(stats, cfg, final=False)
                continue
            stats.episode_lengths.append(len(steps))
            episode = len(stats.episode_lengths) - 1
            for step_index, step in enumerate(steps[: total - graph]):
                rows = slice(graph * n, (graph + 1) * n)
                nodes[keys.GRAPH_ID][rows] = graph
                nodes[keys.EPISODE_ID][rows] = episode
                nodes[keys.STEP][rows] = step_index
                nodes[keys.NODE][rows] = np.arange(n)
                for axis in range(3):
                    nodes[keys.SIZE[axis]][rows] = scene.sizes[:, axis]
                    nodes[keys.POS[axis]][rows] = step.pos[:, axis]
                    nodes[keys.GOAL[axis]][rows] = scene.goal[:, axis]
                    graphs[keys.DEST[axis]][graph] = step.move.dest[axis]
                nodes[keys.LABEL][rows] = step.labels
                object_types.extend(scene.object_types)
                graphs[keys.GRAPH_ID][graph] = graph
                graphs[keys.EPISODE_ID][graph] = episode
                graphs[keys.STEP][graph] = step_index
                graphs[keys.N_OBJECTS][graph] = n
                graphs[keys.ACTION_NODE][graph] = step.move.node
                graphs[keys.ACTION_KIND][graph] = step.move.kind
                graph += 1
            bar.update(min(len(steps), bar.total - bar.n))
    _check_drop_rate(stats, cfg, final=True)
    columns = {**nodes, keys.OBJECT_TYPE: object_types}
    nodes_table = pa.table(
        {name: columns[name] for name in NODES_SCHEMA.names}, schema=with_version(NODES_SCHEMA)
    )
    graphs_table = pa.table(graphs, schema=with_version(GRAPHS_SCHEMA))
    return nodes_table, graphs_table, stats


def _check_drop_rate(stats: GenerationStats, cfg: GenerateConfig, final: bool) -> None:
    if not final and stats.scenes_sampled < MIN_SCENES_FOR_DROP_CHECK:
        return
    if stats.scenes_dropped > cfg.max_drop_fraction * stats.scenes_sampled:
        raise PantryError(
            f"the table is too crowded for {cfg.n_objects} objects: {stats.scenes_dropped} of "
            f"{stats.scenes_sampled} scenes had no intermediate pose (limit "
            f"{cfg.max_drop_fraction:.0%}); use fewer objects or a larger table"
        )


def _parquet_bytes(table: pa.Table, sorting: tuple[pq.SortingColumn, ...]) -> bytes:
    sink = pa.BufferOutputStream()
    # Fixed writer options: same table, same bytes.
    pq.write_table(
        table,
        sink,
        compression="zstd",
        write_statistics=True,
        use_dictionary=[keys.OBJECT_TYPE],
        sorting_columns=sorting,
    )
    return sink.getvalue().to_pybytes()


def build_info(
    cfg: GenerateConfig, nodes: pa.Table, graphs: pa.Table, stats: GenerationStats, digests: dict[str, str]
) -> dict:
    labels = nodes.column(keys.LABEL).to_numpy()
    counts = np.bincount(labels, minlength=keys.N_CLASSES)
    lengths = np.array(stats.episode_lengths)
    return {
        "schema_version": keys.SCHEMA_VERSION,
        "pantry_version": __version__,
        "seed": cfg.seed,
        "config": dataclasses.asdict(cfg),
        "counts": {
            "graphs": cfg.n_graphs,
            "nodes": int(len(labels)),
            "episodes": int(len(lengths)),
            "scenes_sampled": stats.scenes_sampled,
            "scenes_dropped": stats.scenes_dropped,
        },
        "episode_length": {"mean": float(lengths.mean()), "max": int(lengths.max())},
        "label_histogram": {name: int(c) for name, c in zip(keys.LABEL_NAMES, counts)},
        "label_fraction": {
            name: round(float(c) / len(labels), 6) for name, c in zip(keys.LABEL_NAMES, counts)
        },
        "features": features_json(),
        "stats": {
            keys.CONFIG_NODES: column_stats(nodes, NODE_FEATURES),
            keys.CONFIG_GRAPHS: column_stats(graphs, GRAPH_FEATURES),
        },
        "splits": {},  # a dataset is one pool; each training run saves its split in split.parquet
        "sha256": digests,
    }


def write_dataset(out: str | Path, cfg: GenerateConfig, progress: bool = False) -> dict:
    """Generate the dataset for `cfg` into folder `out`, committed whole, and return its info."""
    # Claim the destination first, so an unwritable or foreign `out` fails before the work.
    with commit_output(out, "generate", overwrite=cfg.overwrite, config=content_config(cfg)) as tmp:
        nodes, graphs, stats = generate_tables(cfg, progress)
        blobs = {
            keys.NODES_FILE: _parquet_bytes(nodes, NODES_SORTING),
            keys.GRAPHS_FILE: _parquet_bytes(graphs, GRAPHS_SORTING),
        }
        digests = {name: hashlib.sha256(blob).hexdigest() for name, blob in blobs.items()}
        info = build_info(cfg, nodes, graphs, stats, digests)
        (tmp / keys.DATA_DIR).mkdir()
        (tmp / keys.META_DIR).mkdir()
        for name, blob in blobs.items():
            (tmp / name).write_bytes(blob)
        (tmp / keys.INFO_FILE).write_text(strict_json(info))
        (tmp / keys.CARD_FILE).write_text(dataset_card(info))
    return info


# Keys that change where or how a dataset is written, not what it contains.
NOT_CONTENT = ("out", "overwrite", "progress")


def content_config(cfg: GenerateConfig) -> dict:
    return {k: v for k, v in dataclasses.asdict(cfg).items() if k not in NOT_CONTENT}


def ensure_dataset(cfg: GenerateConfig) -> tuple[dict, bool]:
    """(info, created): reuse `cfg.out` if it holds this exact dataset, else generate it.

    A folder holding a dataset made with another config is only replaced with
    `overwrite=true`; a folder pantry did not write is never touched (pantry.outputs).
    """
    existing = check_out(cfg.out, "generate")
    if existing is not None:
        old = {k: v for k, v in (existing.config or {}).items() if k not in NOT_CONTENT}
        if old == content_config(cfg):
            try:
                return read_info(cfg.out), False
            except PantryError:
                if not cfg.overwrite:
                    raise
        elif not cfg.overwrite:
            raise PantryError(
                f"out={cfg.out!r} already holds a dataset made with another config; "
                "pass overwrite=true to replace it"
            )
    return write_dataset(cfg.out, cfg, progress=cfg.progress), True
