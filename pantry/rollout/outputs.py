"""What a rollout leaves in OUT: the episodes table and the headline metrics (DESIGN.md section 7).

`rollouts.mcap` is written by `pantry.rollout.logs.rollout_log` while the episodes run; this
module checks OUT before any work and writes `episodes.parquet` and `metrics.json`.
All three go into OUT's staging folder and are committed together (pantry.outputs).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa

from pantry import keys
from pantry.config import RolloutConfig
from pantry.errors import PantryError
from pantry.outputs import check_out, strict_json
from pantry.parquet import parquet_bytes
from pantry.provenance import provenance_json
from pantry.sim import loop_metrics

if TYPE_CHECKING:  # runtime imports would be circular: the runner imports this module
    from pantry.rollout.results import EpisodeResult
    from pantry.rollout.trained_run import TrainedRun

EPISODES_SCHEMA = pa.schema(
    [
        ("episode", pa.int32()),
        ("scene", pa.int32()),  # scene index k: drawn from default_rng([seed, k])
        ("n_objects", pa.int16()),
        ("policy", pa.string()),
        ("success", pa.bool_()),
        ("steps", pa.int32()),
        ("expert_steps", pa.int32()),
        ("illegal_moves", pa.int32()),
        ("reason", pa.string()),
    ]
)


@dataclass
class RolloutSummary:
    """Where a rollout wrote, its metrics.json (numbers) and what it measured (provenance inputs)."""

    out: Path
    metrics: dict
    inputs: dict

    def line(self) -> str:
        """The one line the command prints."""
        m = self.metrics | self.inputs
        ratio = "n/a" if m.get("mean_steps_ratio") is None else f"{m['mean_steps_ratio']:.3f}"
        return (
            f"wrote {self.out}: policy {m['policy']}, {m['episodes']} episodes of {m['n_objects']} objects: "
            f"success {m['success_rate']:.1%}, steps/expert {ratio}, illegal moves "
            f"{m['illegal_move_rate']:.1%} of steps ({m['scenes_skipped']} scenes skipped)"
        )


# Keys that change how a rollout runs or where it goes, not what it measures.
NOT_CONTENT = ("out", "overwrite", "progress", "threads")


def content_config(cfg: RolloutConfig) -> dict:
    return {k: v for k, v in dataclasses.asdict(cfg).items() if k not in NOT_CONTENT}


def prepare_out(cfg: RolloutConfig) -> Path:
    """OUT, checked before any work: free, or a rollout pantry wrote (with this config, or overwrite)."""
    existing = check_out(cfg.out, "rollout")
    if existing is not None and existing.config != content_config(cfg) and not cfg.overwrite:
        raise PantryError(
            f"out={cfg.out!r} already holds a rollout made with another config; "
            "pass overwrite=true to replace it"
        )
    return Path(cfg.out)


def episodes_table(results: list[EpisodeResult], cfg: RolloutConfig) -> pa.Table:
    """One row per episode (EPISODES_SCHEMA)."""
    columns = {
        "episode": [r.episode for r in results],
        "scene": [r.scene for r in results],
        "n_objects": [cfg.n_objects] * len(results),
        "policy": [cfg.policy.name] * len(results),
        "success": [r.success for r in results],
        "steps": [r.steps for r in results],
        "expert_steps": [r.expert_steps for r in results],
        "illegal_moves": [r.illegal_moves for r in results],
        "reason": [r.reason for r in results],
    }
    return pa.table(columns, schema=EPISODES_SCHEMA)


def headline_rates(
    success: list[bool], steps: list[int], expert_steps: list[int], illegal_moves: list[int]
) -> dict:
    """success_rate, mean_steps_ratio and illegal_move_rate of episodes, column by column.

    The one definition: metrics.json and the report's rollout table both use it.
    """
    total = sum(steps)
    # Over solved episodes only: a failure's length says nothing about efficiency.
    ratios = [s / e for ok, s, e in zip(success, steps, expert_steps) if ok and e > 0]
    return {
        "success_rate": float(np.mean(success)),
        "mean_steps_ratio": float(np.mean(ratios)) if ratios else None,
        "illegal_move_rate": sum(illegal_moves) / total if total else 0.0,
    }


def metrics(results: list[EpisodeResult], cfg: RolloutConfig, skipped: int) -> dict:
    """metrics.json: the headline rates and counts, numbers only (DVC compares them across commits).

    A rate that is undefined (no solved episode, no model) is left out rather than null.
    """
    steps = sum(r.steps for r in results)
    scored = sum(r.nodes_scored for r in results)
    summary = {
        "episodes": len(results),
        **headline_rates(
            [r.success for r in results],
            [r.steps for r in results],
            [r.expert_steps for r in results],
            [r.illegal_moves for r in results],
        ),
        "mean_steps": steps / len(results),
        "mean_expert_steps": float(np.mean([r.expert_steps for r in results])),
        "outcomes": {reason: sum(r.reason == reason for r in results) for reason in keys.OUTCOME_REASONS},
        # How often the model's argmax class matched the expert's label on the states it visited
        # (off the expert's trajectory, unlike test accuracy); absent without a model.
        "label_accuracy": sum(r.nodes_agreed for r in results) / scored if scored else None,
        "scenes_skipped": skipped,
    }
    return {k: v for k, v in summary.items() if v is not None}


def inputs(cfg: RolloutConfig, run: TrainedRun | None) -> dict:
    """What the rollout measured (provenance.json): a later run with the same inputs reuses it."""
    facts = {
        "policy": cfg.policy.name,
        "n_objects": cfg.n_objects,
        "episodes": cfg.episodes,
        "seed": cfg.seed,
        "step_budget": cfg.step_budget,
        "log": keys.ROLLOUT_MCAP if cfg.log else None,
    }
    if run is not None:
        facts |= {"run": cfg.run, "model": run.model_config.name, "checkpoint_sha256": run.checkpoint_sha256}
    return facts


def write_outputs(
    out: Path,
    cfg: RolloutConfig,
    results: list[EpisodeResult],
    skipped: int,
    run: TrainedRun | None,
    unstable: int | None = None,
) -> RolloutSummary:
    """Write episodes.parquet, provenance.json and metrics.json into `out` (the staging folder)."""
    table = episodes_table(results, cfg)
    facts = inputs(cfg, run)
    summary = metrics(results, cfg, skipped)
    if cfg.simulated:  # the simulator's columns and metrics, and its timings beside them
        for name, kind, values in loop_metrics.episode_columns(results):
            table = table.append_column(pa.field(name, kind), pa.array(values, type=kind))
        summary[keys.METRICS_SIM] = loop_metrics.sim_metrics(results, unstable)
        # metrics.json holds numbers only: how the loop perceived and acted is provenance
        facts |= {"perception": cfg.perception, "executor": cfg.executor}
        (out / loop_metrics.TIMING_FILE).write_text(strict_json(loop_metrics.timing(results)))
    (out / keys.EPISODES_FILE).write_bytes(parquet_bytes(table))
    (out / keys.PROVENANCE_FILE).write_text(provenance_json(facts))
    (out / keys.METRICS_JSON).write_text(strict_json(summary))
    return RolloutSummary(out, summary, facts)
