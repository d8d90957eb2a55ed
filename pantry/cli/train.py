"""pantry train model=gnn data=datasets/n5_s0 seed=0 epochs=100 out=runs/gnn_s0

Trains one model on one or more datasets and writes checkpoint, metrics and config;
with `evaluate.n_objects=[...]` it then scores the run zero-shot into OUT/eval.
"""

from __future__ import annotations

from omegaconf import DictConfig

from pantry.cli.app import to_schema
from pantry.config import EvaluateConfig, TrainConfig
from pantry.evaluate.zero_shot import evaluate_run
from pantry.train.loop import train


def run(cfg: DictConfig) -> None:
    config: TrainConfig = to_schema(cfg)
    final = train(config)
    status = "up to date (same config and data)" if final.get("up_to_date") else "wrote"
    accuracies = ", ".join(
        f"{split} {final[f'{split}_accuracy']:.3f}"
        for split in ("train", "test", "val")
        if f"{split}_accuracy" in final
    )
    print(f"{status} {config.out}: {config.model.name} after {final['epochs']} epochs, accuracy {accuracies}")
    zero_shot = config.evaluate
    if zero_shot.n_objects:
        eval_cfg = EvaluateConfig(
            run=config.out,
            n_objects=list(zero_shot.n_objects),
            n_graphs=zero_shot.n_graphs,
            seed=zero_shot.seed,
            data_root=zero_shot.data_root,
            out=f"{config.out}/eval",
            progress=config.progress,
            threads=config.threads,
        )
        rows = evaluate_run(eval_cfg)
        scores = ", ".join(f"n={r['n_objects']}: {r['accuracy']:.3f}" for r in rows if r["applicable"])
        print(f"wrote {eval_cfg.out}: zero-shot accuracy {scores}")
