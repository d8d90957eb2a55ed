"""The paper's protocol end to end: generate, train x seeds, evaluate zero-shot, report.

Every stage reuses outputs that already exist with the same config (datasets by
config, runs by config and data fingerprint, evaluations by checkpoint and data
hashes), so an interrupted `pantry reproduce` picks up where it stopped.
"""

from __future__ import annotations

import concurrent.futures as futures
import dataclasses
import hashlib
import json
import multiprocessing
import time
from collections.abc import Callable, Iterable
from pathlib import Path

from omegaconf import OmegaConf

from pantry import keys
from pantry.atomic import write_text
from pantry.config import (
    EvaluateConfig,
    ModelConfig,
    PolicyConfig,
    ReproduceConfig,
    RolloutConfig,
    TrainConfig,
)
from pantry.dataset import ensure_dataset
from pantry.evaluate.zero_shot import evaluate_run, evaluation_datasets, generator_config
from pantry.outputs import claim_folder

Log = Callable[[str], None]


def _pool_map(function: Callable, jobs: list, workers: int) -> list:
    """`map` over worker processes (spawned: no forked torch thread pools), or in-process for one."""
    if workers <= 1 or len(jobs) <= 1:
        return [function(job) for job in jobs]
    context = multiprocessing.get_context("spawn")
    with futures.ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        return list(pool.map(function, jobs))


def _timed(name: str, log: Log, work: Callable[[], object]) -> object:
    start = time.perf_counter()
    result = work()
    log(f"[{name}] {time.perf_counter() - start:.1f} s")
    return result


def train_configs(cfg: ReproduceConfig, train_data: str) -> list[TrainConfig]:
    """One training run per model and seed, under OUT/train/<model>_s<seed>."""
    runs = []
    for name in cfg.models:
        for seed in range(cfg.seeds):
            runs.append(
                TrainConfig(
                    data=[train_data],
                    seed=seed,
                    epochs=cfg.epochs,
                    batch_size=cfg.batch_size,
                    lr=cfg.lr,
                    split=cfg.split,
                    out=f"{cfg.out}/train/{name}_s{seed}",
                    progress=False,
                    model=ModelConfig(name=name, n_objects=cfg.train_objects),
                )
            )
    return runs


def rollout_configs(cfg: ReproduceConfig) -> list[RolloutConfig]:
    """Every policy at every object count, on the first seed's run of `rollout_model`."""
    run = f"{cfg.out}/train/{cfg.rollout_model}_s0"
    return [
        RolloutConfig(
            run=run,
            policy=PolicyConfig(name=policy),
            n_objects=n,
            episodes=cfg.rollout_episodes,
            seed=cfg.rollout_seed,
            out=f"{run}/rollout_{policy}_n{n}",
            progress=False,
            world=cfg.world,
            expert=cfg.expert,
        )
        for n in cfg.rollout_objects
        for policy in cfg.rollout_policies
    ]


def _rollout(job: RolloutConfig) -> dict:
    """Roll out `job`, unless OUT already holds this rollout of this very checkpoint."""
    out = Path(job.out)
    try:
        done = json.loads((out / keys.METRICS_JSON).read_text())
        checkpoint = hashlib.sha256((Path(job.run) / keys.CHECKPOINT_FILE).read_bytes()).hexdigest()
        same = (
            done["policy"],
            done["n_objects"],
            done["episodes"],
            done["seed"],
            done["checkpoint_sha256"],
        ) == (job.policy.name, job.n_objects, job.episodes, job.seed, checkpoint)
        if same and (out / keys.EPISODES_FILE).is_file() and (out / keys.ROLLOUT_MCAP).is_file():
            return done
    except (OSError, ValueError, KeyError):
        pass
    from pantry.rollout.runner import rollout

    return rollout(job).metrics


def _train(run: TrainConfig) -> dict:
    from pantry.train.loop import train  # imported in the worker: keeps spawn start-up lean

    return train(run)


def _eval_datasets_job(job: tuple[EvaluateConfig, str]) -> list[str]:
    evaluation, train_data = job
    return evaluation_datasets(evaluation, [train_data])


def reproduce(cfg: ReproduceConfig, log: Log = print) -> dict:
    """Run the whole protocol into `cfg.out`; returns paths and headline figures."""
    start = time.perf_counter()
    # OUT holds the runs, evaluations, rollouts and report, each a committed output of its own.
    claim_folder(cfg.out, "reproduce", files=("reproduce.yaml",))
    base = {"world": dataclasses.asdict(cfg.world), "expert": dataclasses.asdict(cfg.expert)}
    train_data = f"{cfg.data_root}/n{cfg.train_objects}_s{cfg.train_seed}"
    gen = generator_config(
        base, cfg.train_objects, cfg.train_graphs, cfg.train_seed, train_data, cfg.progress
    )
    _timed("generate training data", log, lambda: ensure_dataset(gen))

    evaluation = EvaluateConfig(
        run="",
        n_objects=list(cfg.eval_objects),
        n_graphs=cfg.eval_graphs,
        seed=cfg.eval_seed,
        data_root=f"{cfg.data_root}/eval",
        progress=False,
    )

    def generate_eval() -> list[str]:
        # One process per dataset: evaluation_datasets would generate them one after another.
        jobs = [
            dataclasses.replace(evaluation, n_objects=[n]) for n in sorted(cfg.eval_objects, reverse=True)
        ]
        _pool_map(_eval_datasets_job, [(job, train_data) for job in jobs], cfg.jobs)
        return evaluation_datasets(evaluation, [train_data])

    eval_data = _timed("generate evaluation data", log, generate_eval)

    runs = train_configs(cfg, train_data)
    finals = _timed(f"train {len(runs)} runs", log, lambda: _pool_map(_train, runs, cfg.jobs))

    eval_jobs = [
        dataclasses.replace(evaluation, run=run.out, out=f"{run.out}/eval", data=list(eval_data))
        for run in runs
    ]
    _timed(f"evaluate {len(eval_jobs)} runs", log, lambda: _pool_map(evaluate_run, eval_jobs, cfg.jobs))

    rollouts = rollout_configs(cfg)
    _timed(f"rollout {len(rollouts)} configs", log, lambda: _pool_map(_rollout, rollouts, cfg.jobs))

    from pantry.report import write_report  # the last stage: imports everything above it

    report_dir = Path(cfg.out) / "report"
    _timed("report", log, lambda: write_report(Path(cfg.out), report_dir))
    write_text(Path(cfg.out) / "reproduce.yaml", OmegaConf.to_yaml(OmegaConf.structured(cfg)))
    log(f"[total] {time.perf_counter() - start:.1f} s")
    return {
        "train_data": train_data,
        "eval_data": eval_data,
        "runs": [r.out for r in runs],
        "finals": finals,
        "report": str(report_dir),
    }


def summarise_finals(finals: Iterable[dict]) -> dict[str, list[float]]:
    by_model: dict[str, list[float]] = {}
    for final in finals:
        by_model.setdefault(final["model"], []).append(final["test_accuracy"])
    return by_model
