"""Shards of one dataset merged into the dataset generated in one go, byte for byte.

    pantry generate n_graphs=200000 block_size=1000 shard=0 num_shards=4 out=datasets/big_shards/0   (... 1, 2, 3)
    pantry merge shards=[datasets/big_shards/0,datasets/big_shards/1,datasets/big_shards/2,datasets/big_shards/3] out=datasets/big

A dataset is a sequence of blocks, each generated from its own random stream
(`generate_block`); a shard holds a contiguous run of them with graph and
episode ids counted from 0. Merging reads the shards back, puts their states in
block order, renumbers graphs and episodes across them, and writes the result
through the same writer as `pantry generate`, so equal states give equal bytes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from omegaconf import OmegaConf

from pantry import keys
from pantry.config import GenerateConfig
from pantry.dataset.generate import (
    BlockStats,
    GenerationStats,
    _check_drop_rate,
    build_tables,
    content_config,
    write_tables,
)
from pantry.dataset.reader import read_tables
from pantry.errors import PantryError
from pantry.outputs import check_out

# Config keys in which the shards of one dataset differ.
SHARD_KEYS = ("shard", "num_shards")


def _config_of(info: dict, where: str) -> GenerateConfig:
    try:
        merged = OmegaConf.merge(OmegaConf.structured(GenerateConfig), info["config"])
        return OmegaConf.to_object(merged)
    except Exception as err:  # a foreign or damaged info.json: name it, in one line
        raise PantryError(f"{where} does not hold a generate config pantry can read: {err}") from None


def _state_columns(nodes: pa.Table, graphs: pa.Table, n: int, names: list[str]) -> dict[str, np.ndarray]:
    """Per-state arrays (T, ...) of one dataset, as `build_tables` takes them."""

    def per_node(name: str) -> np.ndarray:
        return nodes.column(name).to_numpy().reshape(-1, n)

    def xyz(columns: tuple[str, ...], table_per_node: bool = True) -> np.ndarray:
        if table_per_node:
            return np.stack([per_node(c) for c in columns], axis=-1)
        return np.stack([graphs.column(c).to_numpy() for c in columns], axis=-1)

    encoded = pc.dictionary_encode(nodes.column(keys.OBJECT_TYPE)).combine_chunks()
    index = {name: k for k, name in enumerate(names)}
    lookup = np.array([index.get(name, -1) for name in encoded.dictionary.to_pylist()], dtype=np.int64)
    codes = lookup[encoded.indices.to_numpy(zero_copy_only=False)].reshape(-1, n)
    return {
        "episode": graphs.column(keys.EPISODE_ID).to_numpy(),
        "step": graphs.column(keys.STEP).to_numpy(),
        "types": codes,
        "sizes": xyz(keys.SIZE),
        "pos": xyz(keys.POS),
        "goal": xyz(keys.GOAL),
        "labels": per_node(keys.LABEL),
        "node": graphs.column(keys.ACTION_NODE).to_numpy(),
        "kind": graphs.column(keys.ACTION_KIND).to_numpy(),
        "dest": xyz(keys.DEST, table_per_node=False),
    }


def _overlaps(a: Path, b: Path) -> bool:
    return a == b or a.is_relative_to(b) or b.is_relative_to(a)


def merge_shards(
    shards: list[str | Path],
    out: str | Path,
    overwrite: bool = False,
    expected: list[dict[str, str]] | None = None,
) -> dict:
    """Merge the shard folders `shards` (all N of one dataset, any order) into folder `out`.

    Every shard's files are checked against the sha256 in its info.json as they are
    read; `expected`, one {file: sha256} per shard, is what the tasks that wrote
    them reported, so a shard that some other writer replaced since (a lost node's
    attempt finishing late, say) is refused rather than merged.
    One unsharded dataset in an older layout merges into the current one, in place
    with `out=` itself and `overwrite=true` (what its readers' error says to run).
    """
    if expected is not None and len(expected) != len(shards):
        raise PantryError(f"{len(expected)} digests given for {len(shards)} shards: one per shard")
    if not shards:
        raise PantryError("shards is empty: name the shard folders to merge, e.g. shards=[a,b]")
    check_out(out, "generate")  # a folder pantry did not write fails here, before any reading
    target = Path(out).resolve()
    inside = [str(p) for p in shards if len(shards) > 1 and _overlaps(Path(p).resolve(), target)]
    if inside:
        raise PantryError(
            f"out={str(out)!r} is, holds or lies in shard {inside[0]!r}: the merge would replace a "
            "shard it reads; write the merged dataset to a folder of its own"
        )
    found: dict[int, tuple] = {}
    reference: dict | None = None
    for k, path in enumerate(shards):
        nodes, graphs, info = read_tables(path, old_layout=True)  # merging one converts it
        if expected is not None:
            recorded = {name: info.get("sha256", {}).get(name) for name in expected[k]}
            if recorded != expected[k]:
                raise PantryError(
                    f"shard {str(path)!r} is not the one its task wrote (its sha256 digests differ): "
                    "something replaced it since; generate that shard again"
                )
        cfg = _config_of(info, repr(str(path)))
        shard = info.get("shard") or {"index": 0, "count": 1}
        content = {k: v for k, v in content_config(cfg).items() if k not in SHARD_KEYS}
        if reference is None:
            reference, count = content, shard["count"]
        elif content != reference or shard["count"] != count:
            raise PantryError(
                f"shard {str(path)!r} belongs to another dataset (its config or shard count differs)"
            )
        if shard["index"] in found:
            raise PantryError(f"shard {shard['index']} of {count} is given twice ({str(path)!r})")
        found[shard["index"]] = (nodes, graphs, info, cfg)
    missing = sorted(set(range(count)) - set(found))
    if missing:
        raise PantryError(f"shards {missing} of {count} are missing: a merge needs every shard")
    ordered = [found[k] for k in range(count)]
    cfg = ordered[0][3]
    merged_cfg = OmegaConf.to_object(
        OmegaConf.merge(
            OmegaConf.structured(cfg), {"shard": 0, "num_shards": 1, "out": str(out), "overwrite": overwrite}
        )
    )
    names = list(cfg.world.objects)
    parts = [_state_columns(nodes, graphs, cfg.n_objects, names) for nodes, graphs, _, _ in ordered]
    blocks = [BlockStats(*row) for _, _, info, _ in ordered for row in info["blocks"]]
    offsets = np.cumsum([0] + [info["counts"]["episodes"] for _, _, info, _ in ordered[:-1]])
    columns = {
        "episode": np.concatenate([part["episode"] + off for part, off in zip(parts, offsets)]),
        **{name: np.concatenate([part[name] for part in parts]) for name in parts[0] if name != "episode"},
    }
    stats = GenerationStats(blocks)
    if stats.states != merged_cfg.n_graphs:
        raise PantryError(f"the shards hold {stats.states} states, their dataset {merged_cfg.n_graphs}")
    _check_drop_rate(stats.scenes_sampled, stats.scenes_dropped, merged_cfg, final=True)
    nodes, graphs = build_tables(columns, names)
    return write_tables(out, merged_cfg, nodes, graphs, stats, overwrite=overwrite)
