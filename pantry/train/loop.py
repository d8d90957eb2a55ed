"""The training loop: datasets in, checkpoint and per-epoch metrics out.

Reads top to bottom: load the data once, split it, build the model, then per
epoch shuffle, step through mini-batches of graphs, score every split, and
checkpoint, so an interrupted run resumes exactly where it stopped.
"""

from __future__ import annotations

import dataclasses
import io
import json
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import torch
import torch.nn.functional as F
from omegaconf import OmegaConf
from tqdm import tqdm

from pantry import __version__, keys
from pantry.atomic import write_bytes, write_text
from pantry.config import TrainConfig
from pantry.dataset.tensors import GraphDataset, load_datasets
from pantry.errors import PantryError
from pantry.train.checkpoint import load_checkpoint, model_from_config, save_checkpoint
from pantry.train.metrics import predict, summarise
from pantry.train.rerun_metrics import MetricsStream
from pantry.train.split import split_indices

# Keys that change how a run is executed or shown, not what it computes.
NOT_CONTENT = ("out", "resume", "overwrite", "rerun", "rerun_url", "progress", "threads", "evaluate")
METRIC_NAMES = ["loss", "accuracy", *(f"recall_{name}" for name in keys.LABEL_NAMES)]


def content_config(cfg: TrainConfig, drop: tuple[str, ...] = ()) -> dict:
    return {k: v for k, v in dataclasses.asdict(cfg).items() if k not in NOT_CONTENT + drop}


def run_state(cfg: TrainConfig) -> str:
    """'new', 'done' (same config finished) or 'resume'; raises when `out` holds something else."""
    out = Path(cfg.out)
    done, ckpt = out / keys.METRICS_JSON, out / keys.CHECKPOINT_FILE
    if not ckpt.exists():
        if cfg.resume:
            raise PantryError(f"resume=true but {str(ckpt)!r} does not exist")
        return "new"
    if cfg.overwrite and not cfg.resume:
        return "new"
    payload = load_checkpoint(ckpt)
    same = content_config(cfg, ("epochs",)) == _content(payload["config"], ("epochs",))
    if done.exists() and same and payload["config"]["epochs"] == cfg.epochs:
        return "done"
    if cfg.resume:
        if not same:
            raise PantryError(
                f"resume=true but {str(ckpt)!r} was trained with another config or dataset; "
                "pass overwrite=true to start over"
            )
        return "resume"
    hint = "resume=true to continue it" if not done.exists() else "overwrite=true to replace it"
    raise PantryError(f"out={cfg.out!r} already holds a run with another config or state; pass {hint}")


def _content(config: dict, drop: tuple[str, ...]) -> dict:
    return {k: v for k, v in config.items() if k not in NOT_CONTENT + drop}


def _score(model: torch.nn.Module, part: GraphDataset, include_sizes: bool) -> dict[str, float]:
    return summarise(predict(model, part.features(include_sizes), part.batch, part.n_graphs), part.y)


def _metrics_table(rows: list[dict]) -> pa.Table:
    columns = {"epoch": pa.array([r["epoch"] for r in rows], pa.int32())}
    columns["split"] = pa.array([r["split"] for r in rows], pa.string())
    for name in METRIC_NAMES:
        columns[name] = pa.array([r[name] for r in rows], pa.float64())
    return pa.table(columns)


def _parquet_bytes(table: pa.Table) -> bytes:
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression="zstd")
    return sink.getvalue().to_pybytes()


def train(cfg: TrainConfig) -> dict:
    """Train per `cfg` into `cfg.out` and return the final metrics (metrics.json)."""
    state = run_state(cfg)
    out = Path(cfg.out)
    if state == "done":
        return json.loads((out / keys.METRICS_JSON).read_text()) | {"up_to_date": True}
    torch.set_num_threads(cfg.threads)
    include_sizes = cfg.model.include_sizes
    data = load_datasets(cfg.data)
    if cfg.model.name == "mlp" and bool((data.n_objects != cfg.model.n_objects).any()):
        raise PantryError(
            f"model=mlp is built for exactly {cfg.model.n_objects} objects per scene, but the data "
            f"holds scenes of {sorted(set(data.n_objects.tolist()))} objects"
        )
    splits = split_indices(data, cfg.split, cfg.train_fraction, cfg.test_fraction, cfg.seed)
    parts = {name: data.subset(idx) for name, idx in splits.items() if len(idx)}
    fingerprints = list(data.fingerprints)

    torch.manual_seed(cfg.seed)
    model = model_from_config(cfg.model)
    optimiser = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    batch_order = torch.Generator().manual_seed(cfg.seed)
    rows: list[dict] = []
    first_epoch = 1
    if state == "resume":
        payload = load_checkpoint(out / keys.CHECKPOINT_FILE)
        if payload["fingerprints"] != fingerprints:
            raise PantryError(f"resume=true but the data in {cfg.data} changed since the checkpoint")
        model.load_state_dict(payload["model"])
        optimiser.load_state_dict(payload["optimiser"])
        batch_order.set_state(payload["batch_order"])
        rows = list(payload["metrics"])
        first_epoch = payload["epoch"] + 1
    else:
        # epoch 0: the untrained model, so curves show where learning starts
        rows = [{"epoch": 0, "split": s, **_score(model, p, include_sizes)} for s, p in parts.items()]

    config_dict = dataclasses.asdict(cfg)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise PantryError(f"cannot create out={cfg.out!r}: {err.strerror or err}") from None
    stream = MetricsStream(
        cfg.rerun,
        out / keys.TRAIN_RRD,
        METRIC_NAMES,
        cfg.rerun_url,
        recording_id=f"train-{out.name}-{cfg.seed}",
    )
    for row in rows:  # a resumed run's recording still holds every epoch
        stream.log_epoch(row["epoch"], row["split"], {k: row[k] for k in METRIC_NAMES})

    train_part = parts["train"]
    epochs = range(first_epoch, cfg.epochs + 1)
    bar = tqdm(
        epochs,
        desc=f"train {cfg.model.name} s{cfg.seed}",
        unit="epoch",
        disable=not cfg.progress,
        leave=False,
    )
    for epoch in bar:
        model.train()
        order = torch.randperm(train_part.n_graphs, generator=batch_order)
        for start in range(0, len(order), cfg.batch_size):
            batch = train_part.subset(order[start : start + cfg.batch_size])
            logits = model(batch.features(include_sizes), batch.batch, batch.n_graphs)  # (N, C)
            loss = F.cross_entropy(logits, batch.y)
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
        for split, part in parts.items():
            row = _score(model, part, include_sizes)
            rows.append({"epoch": epoch, "split": split, **row})
            stream.log_epoch(epoch, split, row)
        test_row = rows[-len(parts) + 1] if "test" in parts else rows[-1]
        bar.set_postfix(loss=f"{rows[-len(parts)]['loss']:.3f}", test_acc=f"{test_row['accuracy']:.3f}")
        save_checkpoint(
            out / keys.CHECKPOINT_FILE,
            {
                "model": model.state_dict(),
                "optimiser": optimiser.state_dict(),
                "batch_order": batch_order.get_state(),
                "epoch": epoch,
                "metrics": rows,
                "config": config_dict,
                "fingerprints": fingerprints,
                "split_sizes": {s: len(i) for s, i in splits.items()},
            },
        )
    bar.close()
    stream.close()

    final = {f"{r['split']}_accuracy": r["accuracy"] for r in rows if r["epoch"] == cfg.epochs}
    final |= {f"{r['split']}_loss": r["loss"] for r in rows if r["epoch"] == cfg.epochs}
    final |= {
        "epochs": cfg.epochs,
        "model": cfg.model.name,
        "seed": cfg.seed,
        "split": cfg.split,
        "split_sizes": {s: len(i) for s, i in splits.items()},
        "data": cfg.data,
        "fingerprints": fingerprints,
        "pantry_version": __version__,
    }
    write_bytes(out / keys.METRICS_PARQUET, _parquet_bytes(_metrics_table(rows)))
    buffer = io.StringIO()
    buffer.write(OmegaConf.to_yaml(OmegaConf.create(config_dict)))
    write_text(out / keys.CONFIG_YAML, buffer.getvalue())
    write_text(
        out / keys.METRICS_JSON, json.dumps(final, indent=2, sort_keys=True) + "\n"
    )  # last: marks done
    return final
