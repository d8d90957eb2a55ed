"""profile=beyond's rule-based reference job: the decision tree of pantry.evaluate.reference
fitted on the first seed's training split and scored on the evaluation data and on the world
variants, into OUT/reference/{tree.parquet, tree.json}."""

from __future__ import annotations

import json
from pathlib import Path

from pantry import keys
from pantry.atomic import write_bytes, write_text
from pantry.config import ReproduceConfig, check_world
from pantry.errors import PantryError

TREE_TABLE, TREE_INFO = keys.TREE_TABLE, keys.TREE_INFO


def reference_inputs(
    cfg: ReproduceConfig, train_data: list[str], eval_data: list[str], world_data: dict[str, str]
) -> dict:
    """What the reference depends on: its settings and every dataset's fingerprint (no torch)."""
    from pantry.dataset import fingerprint

    return {
        "depth": cfg.reference_depth,
        "seed": cfg.seeds[0],
        "split": cfg.split,
        "train_options": dict(cfg.train_options),
        "clearance": cfg.world.gripper_clearance,
        "train": [fingerprint(p) for p in train_data],
        "eval": [fingerprint(p) for p in eval_data],
        "worlds": {name: fingerprint(p) for name, p in world_data.items()},
    }


def reference_done(job: tuple) -> dict | None:
    """tree.json when it was made from these very inputs, else None."""
    cfg, train_data, eval_data, world_data = job
    try:
        info = json.loads((Path(cfg.out) / keys.REFERENCE_DIR / TREE_INFO).read_text())
        if info.get("inputs") == reference_inputs(cfg, train_data, eval_data, world_data):
            return info
    except (OSError, ValueError, PantryError):
        pass
    return None


def fit_and_score(job: tuple) -> dict:
    """Fit the tree, score it on every dataset it may serve, write tree.parquet and tree.json."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from pantry.dataset import read_info
    from pantry.dataset.tensors import load_dataset, load_datasets
    from pantry.evaluate.reference import fit_tree, score_tree
    from pantry.reproduce.protocol import train_configs
    from pantry.train.split import split_indices

    cfg, train_data, eval_data, world_data = job
    clearance = cfg.world.gripper_clearance
    run = train_configs(cfg, train_data, [cfg.models[0]], [cfg.seeds[0]])[0]  # the networks' split
    data = load_datasets(train_data)
    train_split = split_indices(data, run.split, run.train_fraction, run.test_fraction, run.seed)["train"]
    fitted = fit_tree(data.subset(train_split), clearance, seed=run.seed, depth=cfg.reference_depth)
    rows = []
    scored = [("", p) for p in eval_data] + list(world_data.items())
    for world, path in scored:
        try:  # the tree has the training world's clearance built in: the rule of every model
            check_world("tree", {"clearance": clearance}, read_info(path)["config"].get("world"), "", "")
        except PantryError:
            continue
        part = load_dataset(path)
        rows.append(
            {"world": world, "n_objects": int(part.n_objects.max()), "n_graphs": part.n_graphs}
            | score_tree(fitted["tree"], part, clearance)
        )
    out = Path(cfg.out) / keys.REFERENCE_DIR
    sink = pa.BufferOutputStream()
    pq.write_table(pa.Table.from_pylist(rows), sink, compression="zstd")
    write_bytes(out / TREE_TABLE, sink.getvalue().to_pybytes())
    info = {k: v for k, v in fitted.items() if k != "tree"} | {
        "inputs": reference_inputs(cfg, train_data, eval_data, world_data),
        "train_states": len(train_split),
    }
    write_text(out / TREE_INFO, json.dumps(info, indent=2) + "\n")
    return info
