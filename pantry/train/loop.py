"""The training loop: datasets in, checkpoint and per-epoch metrics out, per run.

`train_many` reads as its steps: decide each run's state (new, resume or done),
load the data once and split it per seed, open each seed's model (or restore it
from its checkpoint), group the seeds of one config into a cohort that trains as
one stacked model, then per epoch take the optimiser steps, score the splits,
and every `checkpoint_every` epochs write each seed's metrics.parquet and
checkpoint, so an interrupted run resumes exactly where it stopped; last each
seed's final metrics. `train` is the same for one run.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import torch
import torch.nn.functional as F
from omegaconf import OmegaConf

from pantry import keys
from pantry.atomic import write_bytes
from pantry.config import STREAM_ABOVE_BYTES, TrainConfig
from pantry.dataset.reader import dataset_files, dataset_folder, fingerprint, read_info
from pantry.dataset.stream import stream_datasets
from pantry.dataset.tensors import GraphDataset, load_datasets
from pantry.errors import PantryError
from pantry.model import MODELS
from pantry.outputs import check_out, commit_output, settle, staging_path, strict_json
from pantry.parquet import parquet_bytes
from pantry.progress import Progress
from pantry.provenance import provenance_json, read_provenance
from pantry.train.allocator import keep_freed_memory
from pantry.train.batches import Batches, Scored, stackable
from pantry.train.checkpoint import load_checkpoint, model_from_config, save_checkpoint
from pantry.train.metrics import summarise, summarise_stack
from pantry.train.rerun_metrics import MetricsStream, check_reachable
from pantry.train.schedule import Selection, class_weights, lr_at, set_lr
from pantry.train.split import split_indices, split_table
from pantry.train.stack import StackedAdam, StackedModel
from pantry.train.state import NOT_CONTENT, content_config, identity  # noqa: F401 (re-exported)

METRIC_NAMES = list(keys.METRIC_NAMES)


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
    if same:
        _check_same_data(cfg, payload.get("fingerprints"))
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


def _check_same_data(cfg: TrainConfig, recorded: object) -> None:
    """Refuse to call a run up to date (or extend it) when its datasets changed since it trained."""
    now = [fingerprint(d) for d in cfg.data]
    if recorded != now:
        changed = [d for i, d in enumerate(cfg.data) if not isinstance(recorded, list) or
                   i >= len(recorded) or recorded[i] != now[i]]  # fmt: skip
        raise PantryError(
            f"out={cfg.out!r} was trained on {', '.join(changed)}, which holds other data now "
            "(its fingerprint changed since); pass overwrite=true to retrain on the data as it is"
        )


def data_record(cfg: TrainConfig, fingerprints: list[str]) -> list[dict]:
    """What a run records about its training data: path, seed and fingerprint of each dataset."""
    return [  # resolved: where it was, so that the run's readers find it from any folder
        {"path": d, "resolved": str(Path(d).resolve()), "seed": read_info(d).get("seed"), "fingerprint": f}
        for d, f in zip(cfg.data, fingerprints)
    ]


@dataclass
class RunData:
    """The loaded data of one run, split by its seed: the splits' own copies, so that the
    whole dataset they were taken from can be let go before training."""

    fingerprints: tuple[str, ...]  # the datasets', in order
    splits: dict[str, torch.Tensor]  # split name -> graph indices
    parts: dict[str, GraphDataset]  # the non-empty splits

    @property
    def split_sizes(self) -> dict[str, int]:
        return {s: len(i) for s, i in self.splits.items()}


@dataclass
class Member:
    """One seed's run: its config, data and batch order, the rows it scored, where it logs."""

    cfg: TrainConfig
    out: Path  # where its files go: OUT's staging folder, committed whole at the end
    run: RunData
    model: torch.nn.Module  # initial (or resumed) weights; training happens in the stack
    batch_order: torch.Generator
    optimiser_state: dict | None = None  # a resumed run's Adam state
    rows: list[dict] = field(default_factory=list)  # one per (epoch, scored split)
    first_epoch: int = 1
    stream: MetricsStream | None = None
    selection: Selection = field(default_factory=Selection)  # best val epoch so far, patience
    class_weights: torch.Tensor | None = None  # (C,) from its training labels, class_weighted=true
    final: dict | None = None  # set when it is finished (its last epoch, or stopped early)
    epoch_seconds: list[float] = field(default_factory=list)  # wall time of each training pass


@dataclass
class Cohort:
    """Seeds of one config trained as one stacked model (a lone seed is a cohort of one)."""

    members: list[Member]
    model: StackedModel
    optimiser: StackedAdam
    batches: Batches
    scored: dict[str, Scored]  # split -> every member's split, stacked

    @property
    def cfg(self) -> TrainConfig:  # what the members share: all but seed and outputs
        return self.members[0].cfg

    @property
    def active(self) -> list[tuple[int, Member]]:
        """(stack index, member) of the seeds still training (not stopped early)."""
        return [(k, m) for k, m in enumerate(self.members) if m.final is None]


def check_clearance(cfg: TrainConfig) -> None:
    """Refuse a model with a world constant built in (geometric's clearance) whose value is not
    that of the world its training data was generated in (`ModelConfig.check_world`, the rule
    of evaluate and rollout too): its relations would disagree with the expert's labels. A
    dataset without a recorded world is not checked."""
    for path in cfg.data:
        world = (read_info(path).get("config") or {}).get("world")
        cfg.model.check_world(world, f"model={cfg.model.name}", f"dataset {str(path)!r}")


def load_run_data(cfg: TrainConfig, data: GraphDataset) -> RunData:
    """Check the data against the model and split it by `cfg.seed`."""
    check_clearance(cfg)
    if cfg.model.name == "mlp" and bool((data.n_objects != cfg.model.n_objects).any()):
        raise PantryError(
            f"model=mlp is built for exactly {cfg.model.n_objects} objects per scene, but the data "
            f"holds scenes of {sorted(set(data.n_objects.tolist()))} objects"
        )
    splits = split_indices(data, cfg.split, cfg.train_fraction, cfg.test_fraction, cfg.seed)
    if len(splits.get("train", [])) == 0:
        raise PantryError(
            f"train_fraction={cfg.train_fraction} of {data.n_graphs} graphs (split={cfg.split}) leaves "
            "the training split empty; use a larger train_fraction or more data"
        )
    if selects(cfg) and len(splits.get("val", [])) == 0:
        raise PantryError(
            f"patience={cfg.patience} select={cfg.select} needs a validation split, but "
            f"train_fraction={cfg.train_fraction} + test_fraction={cfg.test_fraction} of {data.n_graphs} "
            f"graphs (split={cfg.split}) leaves it empty; lower them or use more data"
        )
    return RunData(data.fingerprints, splits, {n: data.subset(idx) for n, idx in splits.items() if len(idx)})


def selects(cfg: TrainConfig) -> bool:
    """True when the run watches its validation accuracy: early stopping or best-val selection."""
    return cfg.patience > 0 or cfg.select == "best_val"


def open_member(cfg: TrainConfig, status: str, run: RunData, out: Path) -> Member:
    """The seed's untrained model and batch order, or its checkpoint's (in `out`) when resuming."""
    torch.manual_seed(cfg.seed)
    member = Member(cfg, out, run, model_from_config(cfg.model), torch.Generator())
    member.batch_order.manual_seed(cfg.seed)
    member.selection.patience = cfg.patience
    if cfg.class_weighted:
        member.class_weights = class_weights(run.parts["train"].y)
    if status in ("resume", "extend"):
        resume(member)
    write_split(cfg, run, out)
    return member


def write_split(cfg: TrainConfig, run: RunData, out: Path) -> None:
    """split.parquet: which state of which dataset went to train, test or val."""
    counts = [read_info(path)["counts"]["graphs"] for path in cfg.data]
    (out / keys.SPLIT_FILE).write_bytes(parquet_bytes(split_table(cfg.data, counts, run.splits)))


def resume(member: Member) -> None:
    """Load the checkpoint in the member's staging folder: weights, moments, generator, rows."""
    cfg, out = member.cfg, member.out
    payload = load_checkpoint(out / keys.CHECKPOINT_FILE)
    if payload["fingerprints"] != list(member.run.fingerprints):
        raise PantryError(f"resume=true but the data in {cfg.data} changed since the checkpoint")
    # a finished run that selected its best epoch keeps the weights it trained on beside them
    member.model.load_state_dict(payload.get("trained_model", payload["model"]))
    member.optimiser_state = payload["optimiser"]
    if "selection" in payload:
        member.selection.load(payload["selection"])
    member.batch_order.set_state(payload["batch_order"])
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
    member.rows = rows
    member.first_epoch = epoch + 1


def cohort_key(cfg: TrainConfig, status: str, run: RunData) -> tuple:
    """Runs with equal keys train in one stack: same content but the seed, same starting
    epoch, and training splits of one object count and one size."""
    if not stackable([run.parts["train"]]) or not _vmappable(cfg):
        # mixed object counts, the user's own network (torch.func.vmap may not batch its
        # ops, PyG's scatters among them) or one vmap cannot batch: alone, its plain forward
        return (cfg.out,)
    content = json.dumps(content_config(cfg, ("seed",)), sort_keys=True)
    start = 0
    if status in ("resume", "extend"):
        folder = staging_path(cfg.out) if status == "resume" else Path(cfg.out)
        start = int(load_checkpoint(folder / keys.CHECKPOINT_FILE)["epoch"])
    return (content, start, tuple(sorted(run.split_sizes.items())))


def _vmappable(cfg: TrainConfig) -> bool:
    """Whether torch.func.vmap can stack seeds of the run's network: not the user's own, nor
    model=learned (its data-dependent pair list): their seeds train alone, plain forward."""
    return not cfg.model._target_ and getattr(MODELS[cfg.model.name], "stackable", True)


def build_cohort(members: list[Member]) -> Cohort:
    cfg = members[0].cfg
    vectorise = stackable([m.run.parts["train"] for m in members]) and _vmappable(cfg)
    try:
        model = StackedModel([m.model for m in members], vectorise=vectorise)
    except ValueError as err:  # a buffer (BatchNorm's running stats, say) in the user's network
        raise PantryError(f"model {cfg.model.name}: {err}") from None
    optimiser = StackedAdam(model, lr=cfg.lr, fused=cfg.fused)
    for k, member in enumerate(members):
        if member.optimiser_state is not None:
            optimiser.load_seed(k, member.optimiser_state)
    include = cfg.model.include_sizes, cfg.model.include_world
    batches = Batches.of([m.run.parts["train"] for m in members], *include)
    splits = members[0].run.parts
    scored = {s: Scored.of([m.run.parts[s] for m in members], *include) for s in splits}
    return Cohort(members, model, optimiser, batches, scored)


def seed_losses(
    logits: torch.Tensor, y: torch.Tensor, weights: torch.Tensor | None, smoothing: float = 0.0
) -> torch.Tensor:
    """(S,) each seed's mean cross-entropy of logits (S, N, C) against labels (S, N); with
    class weights (S, C) the weighted mean, as `F.cross_entropy(weight=...)` takes it: the sum
    of weighted losses over the sum of the labels' weights.

    `smoothing` > 0 (`intermediate_smoothing`) moves that share of an `intermediate` label's
    mass to `leave`: its loss is -(1 - s) log p(intermediate) - s log p(leave), which is least
    at p(intermediate) = 1 - s. The other labels keep theirs, so a confident `target` ends
    above every `intermediate` in probability, the expert's order of moves (a move to a goal
    before any parking), which the masked policy's ranking of all moves by one probability
    follows; an argmax needs only p(intermediate) above the others.
    """
    n_seeds, n_classes = logits.shape[0], logits.shape[-1]
    flat, labels = logits.flatten(0, 1), y.flatten()
    if smoothing > 0:
        soft = torch.eye(n_classes, dtype=flat.dtype, device=flat.device)
        soft[keys.INTERMEDIATE, keys.INTERMEDIATE], soft[keys.INTERMEDIATE, keys.LEAVE] = (
            1.0 - smoothing,
            smoothing,
        )
        per_node = -(soft[labels] * flat.log_softmax(dim=1)).sum(dim=1).view(n_seeds, -1)
    else:
        per_node = F.cross_entropy(flat, labels, reduction="none").view(n_seeds, -1)
    if weights is None:
        return per_node.mean(dim=1)
    w = weights.gather(1, y)  # (S, N): each node's label weight
    return (per_node * w).sum(dim=1) / w.sum(dim=1)


def train_epoch(cohort: Cohort) -> None:
    """One pass over each seed's training split in mini-batches, in the orders the seeds draw.

    The loss is the sum of the seeds' mean losses, so each seed's gradient is its own.
    """
    model, optimiser, batches = cohort.model, cohort.optimiser, cohort.batches
    orders = torch.stack([torch.randperm(batches.n_graphs, generator=m.batch_order) for m in cohort.members])
    size = cohort.cfg.batch_size
    weights = None
    if cohort.cfg.class_weighted:
        weights = torch.stack([m.class_weights for m in cohort.members])  # (S, C)
    for graphs in batches.batches(orders, size):
        x, batch, n_graphs, y = batches.take(graphs)  # (S, N, F), (N,), G, (S, N)
        logits = model(x, batch, n_graphs)  # (S, N, C)
        loss = seed_losses(logits, y, weights, cohort.cfg.intermediate_smoothing).sum()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()


def scored_splits(cfg: TrainConfig, epoch: int, splits: dict) -> list[str]:
    """The splits scored after `epoch`: test always (the paper's figure 6 is per epoch), val
    too when the run stops early or keeps its best epoch by it, train and val every
    `score_every` epochs and at the start and the end."""
    every = epoch % cfg.score_every == 0 or epoch == cfg.epochs
    return [s for s in splits if s == "test" or every or (s == "val" and selects(cfg))]


@torch.no_grad()
def score_epoch(cohort: Cohort, epoch: int) -> None:
    """Score the splits due after `epoch` for every seed; append the rows and log them."""
    for split in scored_splits(cohort.cfg, epoch, cohort.scored):
        part = cohort.scored[split]
        logits = part.logits(cohort.model)  # (S, N, C)
        rows = summarise_stack(logits, part.y)
        for k, member in cohort.active:
            row = rows[k]
            member.rows.append({"epoch": epoch, "split": split, **row})
            if member.stream is not None:
                member.stream.log_epoch(epoch, split, row)


def checkpoint_due(cfg: TrainConfig, epoch: int) -> bool:
    return epoch % cfg.checkpoint_every == 0 or epoch == cfg.epochs


def select_epoch(cohort: Cohort, epoch: int) -> None:
    """Feed each selecting seed's validation accuracy of `epoch` to its Selection."""
    if not selects(cohort.cfg):
        return
    for k, member in cohort.active:
        [val] = [r for r in member.rows if r["epoch"] == epoch and r["split"] == "val"]
        member.selection.update(epoch, val["accuracy"], cohort.model.seed_state_dict(k))


def write_checkpoint(cohort: Cohort, k: int, epoch: int, last: bool = False) -> None:
    """metrics.parquet (every row so far), then the checkpoint of the cohort's k-th seed.

    The rows live only in metrics.parquet, so a checkpoint stays the same size
    however long the run; resume trims the rows to the checkpoint's epoch. The
    `last` checkpoint of a select=best_val run holds the best epoch's weights as
    its model (what evaluate and rollout load) and the trained ones beside them
    (what extending the run continues from).
    """
    member = cohort.members[k]
    out = member.out
    write_bytes(out / keys.METRICS_PARQUET, parquet_bytes(_metrics_table(member.rows)))
    payload = {
        "model": cohort.model.seed_state_dict(k),
        "optimiser": cohort.optimiser.seed_state_dict(k),
        "batch_order": member.batch_order.get_state(),
        "epoch": epoch,
        "config": dataclasses.asdict(member.cfg),
        "fingerprints": list(member.run.fingerprints),
        "split_sizes": member.run.split_sizes,
    }
    if selects(member.cfg):
        payload["selection"] = member.selection.state()
        if last and member.cfg.select == "best_val":
            payload["trained_model"] = payload["model"]
            payload["model"] = member.selection.best_model
    save_checkpoint(out / keys.CHECKPOINT_FILE, payload)


def final_metrics(member: Member, epoch: int, weights: dict[str, torch.Tensor]) -> dict[str, float]:
    """metrics.json: accuracy and loss per split of the weights the checkpoint holds, numbers
    only (DVC compares them).

    Those are the last epoch's rows, unless the run stopped early or kept its best
    epoch: then every split is scored again with the kept weights (train is only
    scored every `score_every` epochs), and the epoch it stopped at and the epoch
    whose weights it kept are recorded beside them.
    """
    cfg = member.cfg
    if not selects(cfg):
        last = [r for r in member.rows if r["epoch"] == cfg.epochs]
        final = {f"{r['split']}_accuracy": r["accuracy"] for r in last}
        return final | {f"{r['split']}_loss": r["loss"] for r in last}
    model = model_from_config(cfg.model)
    model.load_state_dict(weights)
    final: dict[str, float] = {}
    with torch.no_grad():
        for split, part in member.run.parts.items():
            scored = Scored.of([part], cfg.model.include_sizes, cfg.model.include_world)
            logits = scored.logits(lambda x, batch, n_graphs: model(x[0], batch, n_graphs)[None])[0]
            row = summarise(logits, part.y)
            final |= {f"{split}_accuracy": row["accuracy"], f"{split}_loss": row["loss"]}
    selected = member.selection.best_epoch if cfg.select == "best_val" else epoch
    return final | {"last_epoch": epoch, "selected_epoch": selected}


def member_inputs(member: Member) -> dict:
    """What the run was trained on (provenance.json's inputs)."""
    return {
        "data": list(member.cfg.data),
        "fingerprints": list(member.run.fingerprints),
        "split_sizes": member.run.split_sizes,
    }


def write_final(member: Member, final: dict, inputs: dict) -> None:
    out, cfg = member.out, member.cfg
    (out / keys.EPOCH_CURVE_CSV).write_text(epoch_curve_csv(member.rows))
    (out / keys.CONFIG_YAML).write_text(OmegaConf.to_yaml(OmegaConf.create(dataclasses.asdict(cfg))))
    (out / keys.PROVENANCE_FILE).write_text(provenance_json(inputs))
    (out / keys.METRICS_JSON).write_text(strict_json(final))


def epoch_curve_csv(rows: list[dict]) -> str:
    """accuracy_per_epoch.csv: one line per epoch, accuracy and loss per split (what `dvc plots` reads)."""
    splits = list(dict.fromkeys(r["split"] for r in rows))
    by_epoch: dict[int, dict[str, dict]] = {}
    for r in rows:
        by_epoch.setdefault(int(r["epoch"]), {})[r["split"]] = r
    header = ["epoch"] + [f"{s}_{m}" for m in ("accuracy", "loss") for s in splits]
    lines = [",".join(header)]
    for epoch in sorted(by_epoch):
        got = by_epoch[epoch]
        values = [repr(float(got[s][m])) if s in got else "" for m in ("accuracy", "loss") for s in splits]
        lines.append(",".join([str(epoch), *values]))
    return "\n".join(lines) + "\n"


def open_streams(cohort: Cohort) -> None:
    for member in cohort.members:
        member.stream = MetricsStream(
            member.cfg.rerun,
            member.out / keys.TRAIN_RRD,
            METRIC_NAMES,
            member.cfg.rerun_url,
            recording_id=f"train-{Path(member.cfg.out).name}-{member.cfg.seed}",
        )
        for row in member.rows:  # a resumed run's recording still holds every epoch
            member.stream.log_epoch(row["epoch"], row["split"], {k: row[k] for k in METRIC_NAMES})


def train_cohort(cohort: Cohort) -> list[dict]:
    """Train the cohort's seeds together to their last epoch; returns each seed's final metrics."""
    cfg, first = cohort.cfg, cohort.members[0].first_epoch
    if first == 1:  # epoch 0: the untrained model, so curves show where learning starts
        score_epoch(cohort, 0)
    open_streams(cohort)
    seeds = [m.cfg.seed for m in cohort.members]
    desc = f"train {cfg.model.name} s{seeds[0]}" + (f"+{len(seeds) - 1}" if len(seeds) > 1 else "")
    bar = Progress(cfg.epochs - first + 1, desc, "epochs", cfg.progress)
    for k, member in cohort.active:
        if member.selection.should_stop:  # resumed after it had stopped: its checkpoint is final
            finish(cohort, k, first - 1)
    for epoch in range(first, cfg.epochs + 1):
        if not cohort.active:
            break  # every seed stopped early
        set_lr(cohort.optimiser, lr_at(cfg.lr_schedule, cfg.lr, epoch, cfg.epochs))  # lr_schedule
        started = time.perf_counter()
        train_epoch(cohort)
        seconds = time.perf_counter() - started
        for _, member in cohort.active:
            member.epoch_seconds.append(seconds)
        score_epoch(cohort, epoch)
        select_epoch(cohort, epoch)
        lead = cohort.active[0][1]
        bar.update(**_progress(lead.rows, epoch), s_per_epoch=f"{seconds:.1f}")
        for k, member in cohort.active:
            if member.selection.should_stop or epoch == cfg.epochs:
                finish(cohort, k, epoch)
            elif checkpoint_due(member.cfg, epoch):
                write_checkpoint(cohort, k, epoch)
    bar.close()
    return [member.final or {} for member in cohort.members]


def finish(cohort: Cohort, k: int, epoch: int) -> None:
    """The k-th seed's last checkpoint and final files, at its last epoch or where it stopped;
    the stack trains on without it (its slice runs on, unread)."""
    member = cohort.members[k]
    write_checkpoint(cohort, k, epoch, last=True)
    if member.stream is not None:
        member.stream.close()
    weights = cohort.model.seed_state_dict(k)
    if member.cfg.select == "best_val" and member.selection.best_model is not None:
        weights = member.selection.best_model
    final, inputs = final_metrics(member, epoch, weights), member_inputs(member)
    write_final(member, final, inputs)
    member.final = final | identity(member.cfg) | inputs


def train_many(cfgs: list[TrainConfig], seconds_per_epoch: dict[str, float] | None = None) -> list[dict]:
    """Train every config (each into its own `out`) and return their final metrics, in order.

    Seeds of one config train as one stacked model; a seed's outputs are the same
    bytes whichever seeds it trains beside (pantry/train/stack.py). `seconds_per_epoch`,
    when given, receives each trained run's mean wall time of a training pass, by `out`
    (kept out of the outputs: a clock is no function of config and seed).
    """
    keep_freed_memory()  # no page faults on every step's activations (pantry/train/allocator.py)
    outs = [str(Path(c.out).resolve()) for c in cfgs]
    if len(set(outs)) != len(outs):
        raise PantryError("two of the runs to train share one out folder")
    finals: dict[int, dict] = {}
    todo: list[tuple[int, TrainConfig, str]] = []
    for i, cfg in enumerate(cfgs):
        status = run_state(cfg)
        if status == "done":
            done = json.loads((Path(cfg.out) / keys.METRICS_JSON).read_text())
            inputs = read_provenance(cfg.out).get("inputs", {})
            finals[i] = done | identity(cfg) | inputs | {"up_to_date": True}
        else:
            if cfg.rerun == "connect":  # before any training: the SDK would only fail at the end
                check_reachable(cfg.rerun_url)
            todo.append((i, cfg, status))
    datasets: dict[tuple[str, ...], GraphDataset] = {}  # seeds of one config read the data once
    groups: dict[tuple, list[tuple[int, TrainConfig, str, RunData]]] = {}
    for i, cfg, status in todo:
        data = datasets.get(tuple(cfg.data))
        if data is None:
            read = stream_datasets if streams(cfg) else load_datasets
            data = datasets[tuple(cfg.data)] = read(cfg.data)
        run = load_run_data(cfg, data)
        groups.setdefault(cohort_key(cfg, status, run), []).append((i, cfg, status, run))
    datasets.clear()  # the runs hold their splits: the whole datasets are not needed in training
    data = None  # (the last one read, too)
    for group in groups.values():
        torch.set_num_threads(group[0][1].threads)
        # Every file goes into each run's staging folder, which replaces OUT whole when the
        # last epoch is done (pantry.outputs): the old run goes, with its eval/, rollouts and
        # train.rrd, in the same step; a killed run stays resumable there.
        with contextlib.ExitStack() as commits:
            members = [open_member(c, st, r, _stage(commits, c, st, r)) for _, c, st, r in group]
            results = train_cohort(build_cohort(members))
        if seconds_per_epoch is not None:
            for member in members:
                seconds_per_epoch[member.cfg.out] = sum(member.epoch_seconds) / max(
                    1, len(member.epoch_seconds)
                )
        finals.update({i: final for (i, *_), final in zip(group, results, strict=True)})
    return [finals[i] for i in range(len(cfgs))]


def streams(cfg: TrainConfig) -> bool:
    """Whether the run reads its data in record batches: stream=true, or auto and the datasets'
    files exceed STREAM_ABOVE_BYTES (the tensors are the same either way)."""
    if cfg.stream != "auto":
        return cfg.stream == "true"
    size = sum(f.stat().st_size for d in cfg.data for f in dataset_files(dataset_folder(d)) if f.is_file())
    return size > STREAM_ABOVE_BYTES


def _stage(commits: contextlib.ExitStack, cfg: TrainConfig, status: str, run: RunData) -> Path:
    """Open OUT's staging folder for the run (a finished run's files copied in to extend it)."""
    out = Path(cfg.out)
    resume = status in ("resume", "extend")
    # overwrite=True: run_state has already decided that replacing OUT is what was asked.
    staging = commits.enter_context(
        commit_output(
            out,
            "train",
            overwrite=True,
            config=content_config(cfg),
            extra={"data": data_record(cfg, list(run.fingerprints))},  # evaluate's leakage guard
            resume=resume,
            resumable=True,
        )
    )
    if status == "extend":  # copies: the finished run stays whole until the new one commits
        for name in (keys.CHECKPOINT_FILE, keys.METRICS_PARQUET):
            shutil.copyfile(out / name, staging / name)
    return staging


def train(cfg: TrainConfig) -> dict:
    """Train per `cfg` into `cfg.out` and return the final metrics (metrics.json)."""
    return train_many([cfg])[0]


def _progress(rows: list[dict], epoch: int) -> dict[str, str]:
    latest = {r["split"]: r for r in rows if r["epoch"] == epoch}
    shown = {f"{s}_acc": f"{r['accuracy']:.3f}" for s, r in latest.items()}
    return ({"loss": f"{latest['train']['loss']:.3f}"} if "train" in latest else {}) | shown


def _metrics_table(rows: list[dict]) -> pa.Table:
    columns = {keys.EPOCH: pa.array([r["epoch"] for r in rows], pa.int32())}
    columns[keys.SPLIT] = pa.array([r["split"] for r in rows], pa.string())
    for name in METRIC_NAMES:
        columns[name] = pa.array([r[name] for r in rows], pa.float64())
    return pa.table(columns)
