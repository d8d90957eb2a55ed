"""pantry train model=gnn data=datasets/n5_s0 seed=0 epochs=100 out=runs/gnn_s0

Trains one model on one or more datasets and writes checkpoint, metrics and config;
with `evaluate.n_objects=[...]` it then scores the run zero-shot into OUT/eval.
"""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig

from pantry import keys
from pantry.cli.app import to_schema
from pantry.config import EvaluateConfig, TrainConfig
from pantry.evaluate.zero_shot import evaluate_run
from pantry.progress import prefix_lines
from pantry.train.loop import train_many

BASIC_LAUNCHER = "hydra._internal.core_plugins.basic_launcher.BasicLauncher"
_PENDING: list[tuple[int, TrainConfig]] = []  # a sweep's (job number, config), trained together at its end


def run(cfg: DictConfig) -> None:
    config: TrainConfig = to_schema(cfg)
    if _in_process_sweep():
        # Hydra's basic launcher calls us once per job, one after another; collecting the
        # jobs and training them at the end lets the seeds of one config share one stack.
        from hydra.core.hydra_config import HydraConfig

        _PENDING.append((HydraConfig.get().job.num, config))
        return
    timing: dict[str, float] = {}
    _report(config, train_many([config], timing)[0], timing.get(config.out))


def job_span(numbers: list[int]) -> str:
    """`[jobs 0-9] ` for a run of job numbers, `[jobs 0,2,5] ` otherwise, `[job 3] ` for one."""
    if len(numbers) == 1:
        return f"[job {numbers[0]}] "
    ordered = sorted(numbers)
    if ordered == list(range(ordered[0], ordered[-1] + 1)):
        return f"[jobs {ordered[0]}-{ordered[-1]}] "
    return f"[jobs {','.join(map(str, ordered))}] "


def finish() -> None:
    """Train the jobs a sweep collected (called once Hydra's launcher has returned).

    The stacked training's lines belong to every job it trains (`[jobs 0-9]`); each
    job's result line carries its own number, not the last job's."""
    pending = list(_PENDING)
    _PENDING.clear()
    if not pending:
        return
    numbers, configs = [n for n, _ in pending], [c for _, c in pending]
    prefix_lines(job_span(numbers))
    timing: dict[str, float] = {}
    finals = train_many(configs, timing)
    for number, config, final in zip(numbers, configs, finals, strict=True):
        prefix_lines(job_span([number]))
        _report(config, final, timing.get(config.out))


run.finish = finish  # type: ignore[attr-defined]  # run_stage looks for it after a sweep


def _in_process_sweep() -> bool:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if not HydraConfig.initialized():
        return False
    hydra_cfg = HydraConfig.get()
    return hydra_cfg.mode == RunMode.MULTIRUN and hydra_cfg.launcher.get("_target_") == BASIC_LAUNCHER


def _report(config: TrainConfig, final: dict, seconds_per_epoch: float | None = None) -> None:
    status = "up to date (same config and data)" if final.get("up_to_date") else "wrote"
    accuracies = ", ".join(
        f"{split} {final[f'{split}_accuracy']:.3f}"
        for split in ("train", "test", "val")
        if f"{split}_accuracy" in final
    )
    recording = f" (+ {keys.TRAIN_RRD})" if (Path(config.out) / keys.TRAIN_RRD).is_file() else ""
    epochs = f"{final['epochs']} epochs"
    if "last_epoch" in final:  # stopped early or kept its best epoch
        epochs = (
            f"{final['last_epoch']} of {final['epochs']} epochs (weights of epoch {final['selected_epoch']})"
        )
    timing = f", {seconds_per_epoch:.1f} s per epoch" if seconds_per_epoch is not None else ""
    print(
        f"{status} {config.out}{recording}: {config.model.name} after {epochs}{timing}, accuracy {accuracies}"
    )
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
