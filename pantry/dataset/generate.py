"""Scenes and expert episodes into the Parquet dataset of DESIGN.md section 4."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa

from pantry import __version__, keys
from pantry.config import GenerateConfig
from pantry.dataset.card import dataset_card
from pantry.dataset.features import GRAPH_FEATURES, NODE_FEATURES, column_stats, features_json
from pantry.dataset.reader import read_info
from pantry.dataset.schema import GRAPHS_SCHEMA, GRAPHS_SORTING, NODES_SCHEMA, NODES_SORTING, with_version
from pantry.errors import PantryError
from pantry.expert.batch import solve_batch
from pantry.outputs import check_out, commit_output, strict_json
from pantry.parquet import parquet_bytes
from pantry.processes import worker_context
from pantry.progress import Progress
from pantry.provenance import provenance_json
from pantry.world.sampling import draws_per_scene, sample_scenes, table_from_config

MIN_SCENES_FOR_DROP_CHECK = 20  # judge the drop rate early only once it means something
# 2: the dataset is a sequence of blocks, each from its own random stream, solved in batches
# (1, pantry <= 0.1: one random stream, one scene at a time).
GENERATOR_VERSION = 2
MAX_BATCH_CELLS = 200_000  # scenes x n x n per labelling call: keeps (B, n, n, 4) arrays small


@dataclass
class BlockStats:
    """What it took to fill one block: its states, episodes and scenes."""

    states: int
    episodes: int  # solved episodes it holds (its last one may be cut)
    scenes_sampled: int
    scenes_dropped: int
    length_sum: int  # full lengths of those episodes, cut or not
    length_max: int

    def as_list(self) -> list[int]:
        return [
            self.states,
            self.episodes,
            self.scenes_sampled,
            self.scenes_dropped,
            self.length_sum,
            self.length_max,
        ]


@dataclass
class GenerationStats:
    blocks: list[BlockStats] = field(default_factory=list)

    @property
    def states(self) -> int:
        return sum(b.states for b in self.blocks)

    @property
    def scenes_sampled(self) -> int:
        return sum(b.scenes_sampled for b in self.blocks)

    @property
    def scenes_dropped(self) -> int:
        return sum(b.scenes_dropped for b in self.blocks)

    @property
    def episodes(self) -> int:
        return sum(b.episodes for b in self.blocks)

    @property
    def mean_length(self) -> float:
        return sum(b.length_sum for b in self.blocks) / max(1, self.episodes)

    @property
    def max_length(self) -> int:
        return max((b.length_max for b in self.blocks), default=0)


@dataclass
class Block:
    """The states of one block, in order; episode ids count from 0 within the block."""

    index: int
    episode: np.ndarray  # (T,)
    step: np.ndarray  # (T,)
    types: np.ndarray  # (T, n) codes into the catalog's names
    sizes: np.ndarray  # (T, n, 3)
    pos: np.ndarray  # (T, n, 3)
    goal: np.ndarray  # (T, n, 3)
    labels: np.ndarray  # (T, n)
    node: np.ndarray  # (T,)
    kind: np.ndarray  # (T,)
    dest: np.ndarray  # (T, 3)
    stats: BlockStats


def block_count(cfg: GenerateConfig) -> int:
    return -(-cfg.n_graphs // cfg.block_size)


def block_states(cfg: GenerateConfig, b: int) -> int:
    """States in block b: `block_size`, the last block the remainder."""
    return min(cfg.block_size, cfg.n_graphs - b * cfg.block_size)


def shard_blocks(cfg: GenerateConfig) -> range:
    """The blocks shard `cfg.shard` of `cfg.num_shards` generates: a contiguous run, in order."""
    total = block_count(cfg)
    return range(cfg.shard * total // cfg.num_shards, (cfg.shard + 1) * total // cfg.num_shards)


def generate_block(cfg: GenerateConfig, b: int) -> Block:
    """Block b of the dataset of `cfg`: episodes from its own random stream until it is full.

    The stream is `SeedSequence(seed).spawn(...)[b]`; scene s of the block takes
    a fixed count of numbers from it (tries past that come from the stream's own
    child s), so the block depends on (config, seed, b) only: never on how many
    scenes were solved side by side, on the worker that ran it, or on the shard.
    Its last episode is cut to fill the block exactly.
    """
    n, want = cfg.n_objects, block_states(cfg, b)
    table = table_from_config(cfg.world.sized_for(n))  # world=table_large grows with n
    stream = np.random.SeedSequence(cfg.seed, spawn_key=(b,))
    rng = np.random.default_rng(stream)
    spares: dict[int, np.random.Generator] = {}
    first_scene = 0

    def more(scene: int, count: int) -> np.ndarray:
        key = first_scene + scene
        if key not in spares:
            spares[key] = np.random.default_rng(np.random.SeedSequence(cfg.seed, spawn_key=(b, key)))
        return spares[key].random(count)

    parts: list[tuple] = []
    states = episodes = sampled = dropped = length_sum = length_max = 0
    while states < want:
        # Enough scenes for what is left, by the mean episode so far (about n at first).
        mean = length_sum / episodes if episodes else float(n)
        batch = int(
            np.clip(
                np.ceil((want - states) / max(mean, 1.0) * 1.1) + 1, 1, max(1, MAX_BATCH_CELLS // (n * n))
            )
        )
        uniforms = rng.random((batch, draws_per_scene(n)))
        codes, sizes, start, goal = sample_scenes(uniforms, n, cfg.world, more)
        solved = solve_batch(sizes, start, goal, table, cfg.expert.intermediate, cfg.expert.grid_step)
        take = np.zeros(batch, dtype=np.int64)  # states each scene gives the block
        episode_of = np.zeros(batch, dtype=np.int64)
        for s in range(batch):  # scenes in order until the block is full
            if states >= want:
                break
            sampled += 1
            if solved.dropped[s]:
                dropped += 1
                if sampled >= MIN_SCENES_FOR_DROP_CHECK:
                    _check_drop_rate(sampled, dropped, cfg)
                continue
            length = int(solved.lengths[s])
            take[s], episode_of[s] = min(length, want - states), episodes
            states += int(take[s])
            episodes += 1
            length_sum += length
            length_max = max(length_max, length)
        rows = np.flatnonzero(solved.step < take[solved.scene])  # (scene, step) order already
        scene = solved.scene[rows]
        parts.append(
            (
                episode_of[scene],
                solved.step[rows],
                codes[scene],
                sizes[scene],
                solved.pos[rows],
                goal[scene],
                solved.labels[rows],
                solved.node[rows],
                solved.kind[rows],
                solved.dest[rows],
            )
        )
        first_scene += batch
    _check_drop_rate(sampled, dropped, cfg, final=True)
    columns = [np.concatenate(column) for column in zip(*parts)]
    return Block(b, *columns, BlockStats(states, episodes, sampled, dropped, length_sum, length_max))


def generate_blocks(
    cfg: GenerateConfig, blocks: Iterable[int], workers: int = 1, progress: str | bool = False
) -> list[Block]:
    """Blocks `blocks` of `cfg`'s dataset, in order, on `workers` processes.

    Another executor (Ray, a cluster) can run `generate_block(cfg, b)` for each b
    itself and hand the blocks to `tables_from_blocks`: the bytes are the same.
    """
    blocks = list(blocks)
    bar = Progress(len(blocks), f"generate n={cfg.n_objects}", "blocks", progress)
    with bar:
        if workers <= 1 or len(blocks) <= 1:
            done = []
            for b in blocks:
                done.append(generate_block(cfg, b))
                bar.update()
            return done
        context = worker_context(["pantry.dataset.generate"])  # never a fork: pantry.processes
        with context.Pool(min(workers, len(blocks))) as pool:
            done = []
            for block in pool.imap(functools.partial(generate_block, cfg), blocks):
                done.append(block)
                bar.update()
            return done


def tables_from_blocks(
    cfg: GenerateConfig, blocks: list[Block]
) -> tuple[pa.Table, pa.Table, GenerationStats]:
    """(nodes, graphs, stats) of consecutive blocks: graph and episode ids count from 0 across them."""
    offsets = np.cumsum([0] + [blk.stats.episodes for blk in blocks[:-1]])
    columns = {
        "episode": np.concatenate([blk.episode + off for blk, off in zip(blocks, offsets)]),
        **{name: np.concatenate([getattr(blk, name) for blk in blocks]) for name in STATE_FIELDS},
    }
    nodes, graphs = build_tables(columns, list(cfg.world.objects))
    return nodes, graphs, GenerationStats([blk.stats for blk in blocks])


STATE_FIELDS = ("step", "types", "sizes", "pos", "goal", "labels", "node", "kind", "dest")


def build_tables(columns: dict[str, np.ndarray], names: list[str]) -> tuple[pa.Table, pa.Table]:
    """The (nodes, graphs) tables of DESIGN.md section 4 from per-state arrays (T, ...).

    The one place rows are laid out, for generated and merged datasets alike, so
    equal arrays always give equal bytes.
    """
    total, n = columns["labels"].shape
    graph = np.arange(total)
    nodes: dict[str, object] = {
        keys.GRAPH_ID: np.repeat(graph, n),
        keys.EPISODE_ID: np.repeat(columns["episode"], n),
        keys.STEP: np.repeat(columns["step"], n),
        keys.NODE: np.tile(np.arange(n), total),
        keys.LABEL: columns["labels"].reshape(-1),
    }
    codes = pa.array(columns["types"].reshape(-1).astype(np.int32))
    nodes[keys.OBJECT_TYPE] = pa.DictionaryArray.from_arrays(codes, pa.array(names, pa.string())).cast(
        pa.string()
    )
    for axis in range(3):
        nodes[keys.SIZE[axis]] = columns["sizes"][..., axis].reshape(-1)
        nodes[keys.POS[axis]] = columns["pos"][..., axis].reshape(-1)
        nodes[keys.GOAL[axis]] = columns["goal"][..., axis].reshape(-1)
    graphs: dict[str, object] = {
        keys.GRAPH_ID: graph,
        keys.EPISODE_ID: columns["episode"],
        keys.STEP: columns["step"],
        keys.N_OBJECTS: np.full(total, n),
        keys.ACTION_NODE: columns["node"],
        keys.ACTION_KIND: columns["kind"],
        **{keys.DEST[axis]: columns["dest"][:, axis] for axis in range(3)},
    }

    def table(values: dict[str, object], schema: pa.Schema) -> pa.Table:
        arrays = [
            v if isinstance(v, pa.Array) else pa.array(np.ascontiguousarray(v).astype(_numpy_dtype(f.type)))
            for f, v in ((schema.field(name), values[name]) for name in schema.names)
        ]
        return pa.Table.from_arrays(arrays, schema=with_version(schema))

    return table(nodes, NODES_SCHEMA), table(graphs, GRAPHS_SCHEMA)


@functools.cache
def _numpy_dtype(arrow_type: pa.DataType) -> np.dtype:
    """The numpy dtype of an Arrow column type (`to_pandas_dtype` gives the same, but
    imports pandas: a second of every `pantry generate`'s start-up)."""
    return pa.array([], type=arrow_type).to_numpy(zero_copy_only=False).dtype


def generate_tables(
    cfg: GenerateConfig, progress: str | bool = False, workers: int | None = None
) -> tuple[pa.Table, pa.Table, GenerationStats]:
    """Sample scenes, solve them with the expert, and return (nodes, graphs) tables.

    Exactly the states of this shard's blocks (all of `cfg.n_graphs` unsharded);
    each block's last episode is cut to fit. Scenes where the expert finds no
    intermediate pose are dropped and counted; dropping more than
    `cfg.max_drop_fraction` of them means the table is too crowded.
    """
    blocks = generate_blocks(cfg, shard_blocks(cfg), cfg.workers if workers is None else workers, progress)
    nodes, graphs, stats = tables_from_blocks(cfg, blocks)
    _check_drop_rate(stats.scenes_sampled, stats.scenes_dropped, cfg, final=True)
    return nodes, graphs, stats


def _check_drop_rate(sampled: int, dropped: int, cfg: GenerateConfig, final: bool = False) -> None:
    if not final and sampled < MIN_SCENES_FOR_DROP_CHECK:
        return
    if dropped > cfg.max_drop_fraction * sampled:
        raise PantryError(
            f"the table is too crowded for {cfg.n_objects} objects: {dropped} of "
            f"{sampled} scenes had no intermediate pose (limit "
            f"{cfg.max_drop_fraction:.0%}); use fewer objects or a larger table"
        )


def build_info(
    cfg: GenerateConfig, nodes: pa.Table, graphs: pa.Table, stats: GenerationStats, digests: dict[str, str]
) -> dict:
    labels = nodes.column(keys.LABEL).to_numpy()
    counts = np.bincount(labels, minlength=keys.N_CLASSES)
    info = {
        "schema_version": keys.SCHEMA_VERSION,
        "pantry_version": __version__,
        "seed": cfg.seed,
        "config": dataclasses.asdict(cfg),
        "counts": {
            "graphs": stats.states,
            "nodes": int(len(labels)),
            "episodes": stats.episodes,
            "scenes_sampled": stats.scenes_sampled,
            "scenes_dropped": stats.scenes_dropped,
        },
        "episode_length": {"mean": stats.mean_length, "max": stats.max_length},
        "generator_version": GENERATOR_VERSION,
        # per block: states, episodes, scenes sampled, scenes dropped, sum and max of episode lengths
        "blocks": [block.as_list() for block in stats.blocks],
        "label_histogram": {name: int(c) for name, c in zip(keys.LABEL_NAMES, counts)},
        "label_fraction": {
            name: round(float(c) / len(labels), 6) for name, c in zip(keys.LABEL_NAMES, counts)
        },
        "features": features_json(),
        "stats": {
            keys.CONFIG_NODES: column_stats(nodes, NODE_FEATURES),
            keys.CONFIG_GRAPHS: column_stats(graphs, GRAPH_FEATURES),
        },
        # One pool, the `train` split of the card (half-open id ranges); each training run
        # splits it by episode itself and saves the membership in its split.parquet.
        "splits": {
            "train": {
                "graph_id": [0, stats.states],
                "episode_id": [0, stats.episodes],
                "num_graphs": stats.states,
                "num_nodes": int(len(labels)),
            }
        },
        "sha256": digests,
    }
    if cfg.num_shards > 1:
        blocks = shard_blocks(cfg)
        info["shard"] = {"index": cfg.shard, "count": cfg.num_shards, "blocks": [blocks.start, blocks.stop]}
    return info


def write_dataset(out: str | Path, cfg: GenerateConfig, progress: str | bool = False) -> dict:
    """Generate the dataset for `cfg` into folder `out`, committed whole, and return its info."""
    # Claim the destination first, so an unwritable or foreign `out` fails before the work.
    with commit_output(out, "generate", overwrite=cfg.overwrite, config=content_config(cfg)) as tmp:
        nodes, graphs, stats = generate_tables(cfg, progress)
        info = _write_into(tmp, cfg, nodes, graphs, stats)
    return info


def write_tables(
    out: str | Path,
    cfg: GenerateConfig,
    nodes: pa.Table,
    graphs: pa.Table,
    stats: GenerationStats,
    overwrite: bool = False,
) -> dict:
    """Write tables made by `build_tables` as the dataset of `cfg` into folder `out`, committed whole."""
    with commit_output(out, "generate", overwrite=overwrite, config=content_config(cfg)) as tmp:
        info = _write_into(tmp, cfg, nodes, graphs, stats)
    return info


def _write_into(
    tmp: Path, cfg: GenerateConfig, nodes: pa.Table, graphs: pa.Table, stats: GenerationStats
) -> dict:
    """The dataset writer: files, info.json and card of a dataset, into the staging folder `tmp`."""
    blobs = {
        keys.NODES_FILE: parquet_bytes(nodes, NODES_SORTING, use_dictionary=[keys.OBJECT_TYPE]),
        keys.GRAPHS_FILE: parquet_bytes(graphs, GRAPHS_SORTING, use_dictionary=[keys.OBJECT_TYPE]),
    }
    digests = {name: hashlib.sha256(blob).hexdigest() for name, blob in blobs.items()}
    info = build_info(cfg, nodes, graphs, stats, digests)
    for folder in (keys.NODES_DIR, keys.GRAPHS_DIR, keys.META_DIR):
        (tmp / folder).mkdir(parents=True)
    for name, blob in blobs.items():
        (tmp / name).write_bytes(blob)
    (tmp / keys.INFO_FILE).write_text(strict_json(info))
    (tmp / keys.CARD_FILE).write_text(dataset_card(info))
    # Beside info.json, not in it: the dataset's bytes stay a function of config and seed.
    (tmp / keys.META_DIR / keys.PROVENANCE_FILE).write_text(provenance_json())
    return info


# Keys that change where or how a dataset is written, not what it contains.
NOT_CONTENT = ("out", "overwrite", "progress", "workers")


def content_config(cfg: GenerateConfig) -> dict:
    return {k: v for k, v in dataclasses.asdict(cfg).items() if k not in NOT_CONTENT}


def dataset_is_current(cfg: GenerateConfig) -> bool:
    """True when `cfg.out` holds this exact dataset already (ensure_dataset would reuse it)."""
    existing = check_out(cfg.out, "generate")
    if existing is None:
        return False
    old = {k: v for k, v in (existing.config or {}).items() if k not in NOT_CONTENT}
    return old == content_config(cfg)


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
