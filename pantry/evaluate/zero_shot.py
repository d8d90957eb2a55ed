"""Zero-shot evaluation: a trained run scored on fresh datasets, one per object count."""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import numpy as np
import pyarrow as pa
import torch

from pantry import keys
from pantry.config import EvaluateConfig, ModelConfig
from pantry.dataset import fingerprint, read_info
from pantry.dataset.reader import dataset_folder, files_key
from pantry.dataset.tensors import GraphDataset, load_dataset
from pantry.errors import PantryError
from pantry.evaluate.datasets import (  # noqa: F401 (re-exported: callers import them from here)
    _previous,
    evaluation_datasets,
    expand_datasets,
    generator_config,
    previous_evaluation,
)
from pantry.outputs import check_out, commit_output, locate, read_manifest, read_output, strict_json
from pantry.parquet import parquet_bytes
from pantry.paths import run_datasets
from pantry.provenance import provenance_json
from pantry.train.checkpoint import checkpoint_sha256, load_checkpoint, model_from_checkpoint
from pantry.train.metrics import confusion, predict, summarise
from pantry.train.split import read_split

CONFUSION_COLUMNS = list(keys.CONFUSION)
METRIC_COLUMNS = [keys.ACCURACY, keys.LOSS, *keys.RECALL]


PAIRS_PER_PASS = 2_000_000  # (graph, i, j) pairs per forward pass: n = 100 stays near 1 GB


def predict_in_chunks(
    model: torch.nn.Module, data: GraphDataset, include_sizes: bool, include_world: bool = False
) -> torch.Tensor:
    """Logits (N, C) of every node, a few graphs per pass: the pairwise networks hold
    (G, n, n, H) tensors, too large for a thousand 100-object scenes at once."""
    n = int(data.n_objects.max())
    per_pass = max(1, PAIRS_PER_PASS // (n * n))
    if data.n_graphs <= per_pass:
        return predict(model, data.features(include_sizes, include_world), data.batch, data.n_graphs)
    parts = []
    for start in range(0, data.n_graphs, per_pass):
        part = data.subset(torch.arange(start, min(start + per_pass, data.n_graphs)))
        parts.append(predict(model, part.features(include_sizes, include_world), part.batch, part.n_graphs))
    return torch.cat(parts)  # subsets in order: the nodes in the dataset's order


_LOADED: dict[tuple, GraphDataset] = {}
LOADED_MAX = 64  # datasets kept per process: the protocol's 15 evaluation sets, with room


def _loaded(path: str) -> GraphDataset:
    """`load_dataset(path)`, read once per process per state of its files: a worker scores
    every run of the protocol on the same evaluation datasets. Keyed as `fingerprint`
    keys its cache (inode, size, modification and change times of each file), so a
    dataset written anew is read anew; the scoring never modifies the tensors."""
    key = files_key(dataset_folder(path))
    if key is None:
        return load_dataset(path)  # the reader names what is missing
    if key not in _LOADED:
        if len(_LOADED) >= LOADED_MAX:
            _LOADED.clear()
        _LOADED[key] = load_dataset(path)
    return _LOADED[key]


def score_dataset(
    model: torch.nn.Module, model_cfg: ModelConfig, path: str, graph_ids: np.ndarray | None = None
) -> dict:
    """One evaluation row: accuracy, recalls and confusion counts, or not applicable.

    `graph_ids` scores only those states (a run's split) instead of the whole dataset.
    """
    data = _loaded(path)
    if graph_ids is not None:
        data = data.subset(torch.from_numpy(np.asarray(graph_ids, dtype=np.int64)))
    sizes = sorted(set(data.n_objects.tolist()))
    row: dict = {
        "n_objects": sizes[0] if len(sizes) == 1 else -1,
        "n_graphs": data.n_graphs,
        "dataset": str(path),
        "fingerprint": data.fingerprints[0],
    }
    if model_cfg.name == "mlp" and sizes != [model_cfg.n_objects]:
        # The MLP's input layer has room for exactly n objects: other scenes do not fit.
        return row | {"applicable": False} | dict.fromkeys(METRIC_COLUMNS + CONFUSION_COLUMNS)
    logits = predict_in_chunks(model, data, model_cfg.include_sizes, model_cfg.include_world)
    counts = confusion(logits.argmax(1), data.y).flatten().tolist()
    return row | {"applicable": True} | summarise(logits, data.y) | dict(zip(CONFUSION_COLUMNS, counts))


def evaluate_run(cfg: EvaluateConfig) -> list[dict]:
    """Score run `cfg.run` on every evaluation dataset; write evaluation.parquet and metrics.json.

    An earlier evaluation of the same checkpoint on the same datasets is reused.
    """
    torch.set_num_threads(cfg.threads)
    run, manifest = read_output(cfg.run, "train", what="run")
    out = Path(cfg.out)
    content = content_config(cfg)
    existing = check_out(out, "evaluate")  # before any work: OUT must be free or an evaluation
    if existing is not None and existing.config != content and not cfg.overwrite:
        raise PantryError(
            f"out={cfg.out!r} already holds an evaluation made with another config; "
            "pass overwrite=true to replace it"
        )
    payload = load_checkpoint(run)
    model = model_from_checkpoint(payload)
    model_cfg = ModelConfig(**payload["config"]["model"])
    if cfg.split:  # the states one run put in that split, whichever model scores them
        split_run = locate(cfg.split_run)
        split_manifest = read_manifest(split_run)
        split_entries = split_manifest.extra.get("data") if split_manifest is not None else None
        split = read_split(split_run, cfg.split)
        found = run_datasets(split_run, list(split), split_entries)
        chosen = {where: ids for where, ids in zip(found, split.values()) if len(ids)}
        paths = list(chosen)
    else:
        chosen = {}
        entries = manifest.extra.get("data")
        training = run_datasets(run, payload["config"]["data"], entries)
        recorded = [{**e, "path": p} for e, p in zip(entries, training)] if entries else None
        paths = evaluation_datasets(cfg, training, recorded=recorded)
    for path in paths:  # the rule of train and rollout: a fixed world constant must match the data's
        model_cfg.check_world(
            recorded_world(path), f"run {cfg.run!r} (model={model_cfg.name})", f"dataset {str(path)!r}"
        )
    checkpoint_sha = checkpoint_sha256(run)
    dataset_shas = [fingerprint(p) for p in paths]
    if not cfg.split:  # a zero-shot score on states the model trained on would read as generalisation
        trained = {e.get("fingerprint") for e in manifest.extra.get("data") or [] if isinstance(e, dict)}
        seen = [p for p, sha in zip(paths, dataset_shas) if sha in trained]
        if seen:
            raise PantryError(
                f"dataset {str(seen[0])!r} is run {cfg.run!r}'s own training data (the same "
                "fingerprint): its score would count states seen in training; pass split=test to "
                "score the run's held-out states, or data=[...] of other datasets"
            )
    if cfg.split:
        split_sha = hashlib.sha256((split_run / keys.SPLIT_FILE).read_bytes()).hexdigest()
        dataset_shas.append(f"{keys.SPLIT_FILE}:{cfg.split}:{split_sha}")
    previous = _previous(out, checkpoint_sha, dataset_shas) if existing is not None else None
    if previous is not None:
        return previous
    rows = [score_dataset(model, model_cfg, p, chosen.get(p)) for p in paths]
    rows.sort(key=lambda r: r["n_objects"])
    table = pa.Table.from_pylist(rows, schema=evaluation_schema())
    applicable = [r for r in rows if r["applicable"]]
    inputs = {
        "run": cfg.run,
        "model": model_cfg.name,
        "seed": payload["config"]["seed"],
        "evaluation_seed": None if cfg.split else cfg.seed,
        "split": cfg.split or None,
        "split_run": cfg.split_run if cfg.split else None,
        "not_applicable": [r["n_objects"] for r in rows if not r["applicable"]],
        "datasets": [r["dataset"] for r in rows],
        "checkpoint_sha256": checkpoint_sha,
        "dataset_sha256": dataset_shas,
    }
    # Numbers only (DVC compares them across commits); what was scored is in provenance.json.
    metrics = {"accuracy_by_n_objects": {str(r["n_objects"]): r["accuracy"] for r in applicable}}
    if applicable:
        metrics["mean_accuracy"] = float(np.mean([r["accuracy"] for r in applicable]))
    with commit_output(out, "evaluate", overwrite=cfg.overwrite, config=content) as staging:
        (staging / keys.EVALUATION_FILE).write_bytes(parquet_bytes(table))
        (staging / keys.OBJECT_COUNT_CSV).write_text(object_count_csv(applicable))
        (staging / keys.PROVENANCE_FILE).write_text(provenance_json(inputs))
        (staging / keys.METRICS_JSON).write_text(strict_json(metrics))
    return rows


def recorded_world(path: str) -> dict | None:
    """The world a dataset was generated in, as its info.json records it (None: not recorded)."""
    world = (read_info(path).get("config") or {}).get("world")
    return world if isinstance(world, dict) else None


# Keys that change how an evaluation runs or where it goes, not what it measures.
NOT_CONTENT = ("out", "overwrite", "progress", "threads")


def content_config(cfg: EvaluateConfig) -> dict:
    return {k: v for k, v in dataclasses.asdict(cfg).items() if k not in NOT_CONTENT}


def object_count_csv(rows: list[dict]) -> str:
    """accuracy_per_object_count.csv: the applicable rows' accuracy per object count (`dvc plots`)."""
    lines = ["n_objects,accuracy"] + [f"{r['n_objects']},{float(r['accuracy'])!r}" for r in rows]
    return "\n".join(lines) + "\n"


def evaluation_schema() -> pa.Schema:
    return pa.schema(
        [
            ("n_objects", pa.int16()),
            ("n_graphs", pa.int32()),
            ("applicable", pa.bool_()),
            *[(name, pa.float64()) for name in METRIC_COLUMNS],
            *[(name, pa.int64()) for name in CONFUSION_COLUMNS],
            ("dataset", pa.string()),
            ("fingerprint", pa.string()),
        ]
    )
