"""pantry evaluate run=runs/gnn_s0 n_objects=[1,2,...,15] out=runs/gnn_s0/eval

Scores a trained run zero-shot on fresh datasets, one per object count; with
`split=test` (or train, val) on the states that `split_run` (default: the run
itself) put in that split, as recorded in its split.parquet.
"""

from __future__ import annotations

from omegaconf import DictConfig

from pantry.cli.app import to_schema
from pantry.config import EvaluateConfig
from pantry.evaluate.zero_shot import evaluate_run


def run(cfg: DictConfig) -> None:
    config: EvaluateConfig = to_schema(cfg)
    rows = evaluate_run(config)
    scores = ", ".join(
        f"n={r['n_objects']}: {r['accuracy']:.3f}" if r["applicable"] else f"n={r['n_objects']}: n/a"
        for r in rows
    )
    print(f"wrote {config.out}: accuracy {scores}")
