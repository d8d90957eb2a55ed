"""The training loop: datasets in, checkpoint and per-epoch metrics out.

`train` reads as its steps: decide the run's state (new, resume or done), load
and split the data, build the model and optimiser (or restore them from the
checkpoint), then per epoch take the optimiser steps, score the splits, and
every `checkpoint_every` epochs write metrics.parquet and the checkpoint, so an
interrupted run resumes exactly where it stopped; last the final metrics.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import torch
import torch.nn.functional as F
from omegaconf import OmegaConf
from tqdm import tqdm

from pantry import __version__, keys
from pantry.atomic import write_bytes
from pantry.config import TrainConfig
from pantry.dataset.tensors import GraphDataset, load_datasets
from pantry.errors import PantryError
from pantry.outputs import check_out, commit_output, settle, staging_path, strict_json
from pantry.train.batches import Batches, Scored
from pantry.train.checkpoint import load_checkpoint, model_from_config, save_checkpoint
from pantry.train.metrics import summarise
from pantry.train.rerun_metrics import MetricsStream
from pantry.train.split import split_indices

# Keys that change how a run is executed or shown, not what it computes.
NOT_CONTENT = (
    "out",
    "resume",
    "overwrite",
    "rerun",
    "rerun_url",
    "progress",
    "threads",
    "evaluate",
    "checkpoint_every",
)
METRIC_NAMES = ["loss", "accuracy", *(f"recall_{name}" for name in keys.LABEL_NAMES)]


def content_config(cfg: TrainConfig, drop: tuple[str, ...] = ()) -> dict:
    return {k: v for k, v in dataclasses.asdict(cfg).items() if k not in NOT_CONTENT + drop}


def _content(config: dict, drop: tuple[str, ...]) -> dict:
    # a checkpoint from before a config key existed holds that key's default
    defaults = content_config(TrainConfig(data=config.get("data") or ["-"]))
    return {k: config.get(k, defaults.get(k)) for k in defaults if k not in drop}


def run_state(cfg: TrainConfig) -> str:
    """'new', 'done' (same config finished), 'resume' (a killed run's staging folder) or
    'extend' (continue a finished run to more epochs); raises when `out` holds something else.

    A run in progress lives in OUT's staging folder (pantry.outputs) and is committed
    whole when it finishes, so a killed run is resumable and never reads as finished.
    """
    out = Path(cfg.out)
    existing = check_out(out, "train")
    settle(out)  # a staging folder left by a killed swap is not an interrupted run
    partial = staging_path(out) / keys.CHECKPOINT_FILE
    if existing is None and not partial.exists():
        if cfg.resume:
            raise PantryError(f"resume=true but out={cfg.out!r} holds no run to resume")
        return "new"
    if cfg.overwrite and not cfg.resume:
        return "new"
    if cfg.resume and partial.exists():
        payload = load_checkpoint(partial)
        if content_config(cfg, ("epochs",)) != _content(payload["config"], ("epochs",)):
            raise PantryError(
                f"resume=true but the interrupted run in out={cfg.out!r} was trained with another "
                "config; pass overwrite=true to start over"
            )
        return "resume"
    if partial.exists():
        raise PantryError(
            f"out={cfg.out!r} holds an interrupted run; pass resume=true to continue it "
            "or overwrite=true to start over"
        )
    payload = load_checkpoint(out / keys.CHECKPOINT_FILE)
    same = content_config(cfg, ("epochs",)) == _content(payload["config"], ("epochs",))
    if same and payload["config"]["epochs"] == cfg.epochs:
        return "done"
    if cfg.resume and same:
        if cfg.epochs < payload["config"]["epochs"]:
            raise PantryError(
                f"resume=true but out={cfg.out!r} already ran {payload['config']['epochs']} epochs "
                f"(more than epochs={cfg.epochs}); pass overwrite=true to start over"
            )
        return "extend"
    if cfg.resume:
        raise PantryError(
            f"resume=true but {str(out / keys.CHECKPOINT_FILE)!r} was trained with another config or "
            "dataset; pass overwrite=true to start over"
        )
    raise PantryError(
        f"out={cfg.out!r} already holds a run with another config; pass overwrite=true to replace it"
    )


@dataclass
class RunData:
    """The loaded data of one run: its splits as index sets and as ready-to-score tensors."""

    data: GraphDataset
    splits: dict[str, torch.Tensor]  # split name -> graph indices
    scored: dict[str, Scored]  # the non-empty splits, features built once
    batches: Batches  # the training split, for mini-batches

    @property
    def split_sizes(self) -> dict[str, int]:
        return {s: len(i) for s, i in self.splits.items()}


@dataclass
class RunState:
    """What an epoch changes: weights, optimiser moments, the batch-order generator, the rows."""

    model: torch.nn.Module
    optimiser: torch.optim.Optimizer
    batch_order: torch.Generator
    rows: list[dict] = field(default_factory=list)  # one per (epoch, scored split)
    first_epoch: int = 1


def load_run_data(cfg: TrainConfig) -> RunData:
    """Read the datasets, check them against the model, and split them by `cfg.seed`."""
    data = load_datasets(cfg.data)
    if cfg.model.name == "mlp" and bool((data.n_objects != cfg.model.n_objects).any()):
        raise PantryError(
            f"model=mlp is built for exactly {cfg.model.n_objects} objects per scene, but the data "
            f"holds scenes of {sorted(set(data.n_objects.tolist()))} objects"
        )
    splits = split_indices(data, cfg.split, cfg.train_fraction, cfg.test_fraction, cfg.seed)
    include_sizes = cfg.model.include_sizes
    parts = {name: data.subset(idx) for name, idx in splits.items() if len(idx)}
    scored = {name: Scored.of(part, include_sizes) for name, part in parts.items()}
    return RunData(data, splits, scored, Batches.of(parts["train"], include_sizes))


def new_state(cfg: TrainConfig) -> RunState:
    """The untrained model and a fresh optimiser, both seeded by `cfg.seed`."""
    torch.manual_seed(cfg.seed)
    model = model_from_config(cfg.model)
    optimiser = torch.optim.Adam(model.parameters(), lr=cfg.lr, fused=cfg.fused or None)
    return RunState(model, optimiser, torch.Generator().manual_seed(cfg.seed))


def resume_state(cfg: TrainConfig, state: RunState, fingerprints: list[str], out: Path) -> None:
    """Load the checkpoint in `out` (the staging folder): weights, moments, generator, metric rows."""
    payload = load_checkpoint(out / keys.CHECKPOINT_FILE)
    if payload["fingerprints"] != fingerprints:
        raise PantryError(f"resume=true but the data in {cfg.data} changed since the checkpoint")
    state.model.load_state_dict(payload["model"])
    state.optimiser.load_state_dict(payload["optimiser"])
    state.batch_order.set_state(payload["batch_order"])
    epoch = int(payload["epoch"])
    # metrics.parquet is written just before each checkpoint, so it may run ahead of it
    try:
        rows = pq.read_table(out / keys.METRICS_PARQUET).to_pylist()
    except (OSError, pa.ArrowException):
        rows = []
    rows = [r for r in rows if r["epoch"] <= epoch]
    if not rows or rows[-1]["epoch"] != epoch:
        raise PantryError(
            f"resume=true but {str(out / keys.METRICS_PARQUET)!r} does not hold the metrics up to "
            f"the checkpoint's epoch {epoch}; pass overwrite=true to start over"
        )
    state.rows = rows
    state.first_epoch = epoch + 1


def train_epoch(cfg: TrainConfig, state: RunState, batches: Batches) -> None:
    """One pass over the training split in mini-batches, in the order the generator draws."""
    model, optimiser = state.model, state.optimiser
    model.train()
    order = torch.randperm(batches.n_graphs, generator=state.batch_order)
    for start in range(0, len(order), cfg.batch_size):
        x, batch, n_graphs, y = batches.take(order[start : start + cfg.batch_size])
        loss = F.cross_entropy(model(x, batch, n_graphs), y)  # logits (N, C)
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()


def scored_splits(cfg: TrainConfig, epoch: int, splits: dict[str, Scored]) -> list[str]:
    """The splits scored after `epoch`: test always (the paper's figure 6 is per epoch),
    train and val every `score_every` epochs and at the start and the end."""
    every = epoch % cfg.score_every == 0 or epoch == cfg.epochs
    return [s for s in splits if s == "test" or every]


@torch.no_grad()
def score(model: torch.nn.Module, part: Scored) -> dict[str, float]:
    model.eval()
    return summarise(model(part.x, part.batch, part.n_graphs), part.y)


def score_epoch(cfg: TrainConfig, state: RunState, epoch: int, run: RunData, stream: MetricsStream) -> None:
    for split in scored_splits(cfg, epoch, run.scored):
        row = score(state.model, run.scored[split])
        state.rows.append({"epoch": epoch, "split": split, **row})
        stream.log_epoch(epoch, split, row)


def checkpoint_due(cfg: TrainConfig, epoch: int) -> bool:
    return epoch % cfg.checkpoint_every == 0 or epoch == cfg.epochs


def write_checkpoint(cfg: TrainConfig, state: RunState, epoch: int, run: RunData, out: Path) -> None:
    """metrics.parquet (every row so far), then the checkpoint: weights, moments, generator.

    The rows live only in metrics.parquet, so a checkpoint stays the same size
    however long the run; resume trims the rows to the checkpoint's epoch. Both
    go into `out`, the staging folder: a killed run is resumable there.
    """
    write_bytes(out / keys.METRICS_PARQUET, _parquet_bytes(_metrics_table(state.rows)))  # atomic: kills
    save_checkpoint(
        out / keys.CHECKPOINT_FILE,
        {
            "model": state.model.state_dict(),
            "optimiser": state.optimiser.state_dict(),
            "batch_order": state.batch_order.get_state(),
            "epoch": epoch,
            "config": dataclasses.asdict(cfg),
            "fingerprints": list(run.data.fingerprints),
            "split_sizes": run.split_sizes,
        },
    )


def final_metrics(cfg: TrainConfig, state: RunState, run: RunData) -> dict:
    """metrics.json's content: the last epoch's accuracy and loss per split, and provenance."""
    last = [r for r in state.rows if r["epoch"] == cfg.epochs]
    final = {f"{r['split']}_accuracy": r["accuracy"] for r in last}
    final |= {f"{r['split']}_loss": r["loss"] for r in last}
    return final | {
        "epochs": cfg.epochs,
        "model": cfg.model.name,
        "seed": cfg.seed,
        "split": cfg.split,
        "split_sizes": run.split_sizes,
        "data": cfg.data,
        "fingerprints": list(run.data.fingerprints),
        "pantry_version": __version__,
    }


def write_final(cfg: TrainConfig, final: dict, out: Path) -> None:
    (out / keys.CONFIG_YAML).write_text(OmegaConf.to_yaml(OmegaConf.create(dataclasses.asdict(cfg))))
    (out / keys.METRICS_JSON).write_text(strict_json(final))


def train(cfg: TrainConfig) -> dict:
    """Train per `cfg` into `cfg.out` and return the final metrics (metrics.json).

    Every file is written into OUT's staging folder, which replaces OUT whole when
    the last epoch is done (pantry.outputs): the old run goes, with its eval/,
    rollouts and train.rrd, in the same step; a killed run stays resumable there.
    """
    status = run_state(cfg)
    out = Path(cfg.out)
    if status == "done":
        return json.loads((out / keys.METRICS_JSON).read_text()) | {"up_to_date": True}
    torch.set_num_threads(cfg.threads)
    run = load_run_data(cfg)
    resume = status in ("resume", "extend")
    # overwrite=True: run_state has already decided that replacing OUT is what was asked.
    with commit_output(
        out, "train", overwrite=True, config=content_config(cfg), resume=resume, resumable=True
    ) as staging:
        if status == "extend":  # copies: the finished run stays whole until the new one commits
            for name in (keys.CHECKPOINT_FILE, keys.METRICS_PARQUET):
                shutil.copyfile(out / name, staging / name)
        final = _train_into(staging, cfg, run, resume)
    return final


def _train_into(out: Path, cfg: TrainConfig, run: RunData, resume: bool) -> dict:
    """The epochs, from scratch or from the checkpoint in `out` (the staging folder)."""
    state = new_state(cfg)
    if resume:
        resume_state(cfg, state, list(run.data.fingerprints), out)
    else:  # epoch 0: the untrained model, so curves show where learning starts
        state.rows = [{"epoch": 0, "split": s, **score(state.model, p)} for s, p in run.scored.items()]
    stream = MetricsStream(
        cfg.rerun,
        out / keys.TRAIN_RRD,
        METRIC_NAMES,
        cfg.rerun_url,
        recording_id=f"train-{Path(cfg.out).name}-{cfg.seed}",
    )
    for row in state.rows:  # a resumed run's recording still holds every epoch
        stream.log_epoch(row["epoch"], row["split"], {k: row[k] for k in METRIC_NAMES})
    bar = tqdm(
        range(state.first_epoch, cfg.epochs + 1),
        desc=f"train {cfg.model.name} s{cfg.seed}",
        unit="epoch",
        disable=not cfg.progress,
        leave=False,
    )
    for epoch in bar:
        train_epoch(cfg, state, run.batches)
        score_epoch(cfg, state, epoch, run, stream)
        if cfg.progress:
            bar.set_postfix(_progress(state.rows, epoch))
        if checkpoint_due(cfg, epoch):
            write_checkpoint(cfg, state, epoch, run, out)
    bar.close()
    stream.close()

    final = final_metrics(cfg, state, run)
    write_final(cfg, final, out)
    return final


def _progress(rows: list[dict], epoch: int) -> dict[str, str]:
    latest = {r["split"]: r for r in rows if r["epoch"] == epoch}
    shown = {f"{s}_acc": f"{r['accuracy']:.3f}" for s, r in latest.items()}
    return ({"loss": f"{latest['train']['loss']:.3f}"} if "train" in latest else {}) | shown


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
