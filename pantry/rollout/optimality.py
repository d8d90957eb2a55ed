"""How far plans are from the shortest: the expert, learned policies and the optimal planner
on the same small scenes, and the expert's two intermediate strategies compared.

    rows = plan_length_rows(run_dir, world, expert, n_objects=[2, 4, 6], scenes=20, seed=3000)
    rows = strategy_rows(world, grid_step, n_objects=[5, 15, 30], scenes=20, seed=3000)

Scene k at n objects is drawn from `default_rng([seed, n, k])`; scenes the expert cannot solve
(no intermediate pose) are skipped alike for everyone.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pantry.config import ExpertConfig, PolicyConfig, RolloutConfig, WorldConfig
from pantry.expert import NoIntermediatePose, Step, solve
from pantry.expert.optimal import optimal_length
from pantry.keys import INTERMEDIATE
from pantry.world import sample_scene


def _scenes(world: WorldConfig, expert: ExpertConfig, n: int, scenes: int, seed: int):
    """(k, scene, expert plan) for the first `scenes` solvable scenes."""
    k, found = 0, 0
    while found < scenes and k < 4 * scenes + 20:
        scene = sample_scene(np.random.default_rng([seed, n, k]), n, world)
        k += 1
        try:
            plan = solve(scene, expert.intermediate, expert.grid_step)
        except NoIntermediatePose:
            continue
        found += 1
        yield k - 1, scene, plan


def travel(plan: list[Step]) -> float:
    """Total distance the moved objects travel, metres (straight lines, pose to pose)."""
    return float(sum(np.linalg.norm(step.move.dest - step.pos[step.move.node]) for step in plan))


def plan_length_rows(
    run: str,
    world: WorldConfig,
    expert: ExpertConfig,
    n_objects: list[int],
    scenes: int,
    seed: int,
    policies: tuple[str, ...] = ("masked", "ordered", "verified", "lookahead"),
    max_expansions: int = 20000,
) -> list[dict]:
    """One row per scene: plan lengths of the expert, the optimal planner and each policy
    (None where it failed), and the expert's parking moves."""
    from pantry.rollout.runner import build_policy, resolve_config, run_episode

    rows = []
    for n in n_objects:
        base = RolloutConfig(run=run, policy=PolicyConfig(name=policies[0]), n_objects=n, episodes=1,
                             progress=False, log=False, world=world, expert=expert, world_from_run=False)  # fmt: skip
        cfg, trained = resolve_config(base)
        built = {
            p: build_policy(dataclasses.replace(cfg, policy=PolicyConfig(name=p)), trained) for p in policies
        }
        for k, scene, plan in _scenes(world, expert, n, scenes, seed):
            row = {
                "n_objects": n,
                "scene": k,
                "expert_steps": len(plan),
                "expert_parkings": sum(step.move.kind == INTERMEDIATE for step in plan),
                "optimal_steps": optimal_length(scene, expert.grid_step, max_expansions),
            }
            for name, policy in built.items():
                rng = np.random.default_rng([seed, n, k, 1])
                result = run_episode(k, scene, plan, policy, cfg, rng, None, k)
                row[f"{name}_steps"] = result.steps if result.success else None
            rows.append(row)
    return rows


def strategy_rows(
    world: WorldConfig, grid_step: float, n_objects: list[int], scenes: int, seed: int
) -> list[dict]:
    """One row per scene and strategy: the expert's steps and total travel with staging and
    with nearest_free intermediate poses, on the same scenes."""
    rows = []
    for n in n_objects:
        staging = ExpertConfig(intermediate="staging", grid_step=grid_step)
        for k, scene, plan in _scenes(world, staging, n, scenes, seed):
            for strategy in ("staging", "nearest_free"):
                try:
                    steps = plan if strategy == "staging" else solve(scene, strategy, grid_step)
                except NoIntermediatePose:
                    continue
                rows.append(
                    {
                        "n_objects": n,
                        "scene": k,
                        "strategy": strategy,
                        "steps": len(steps),
                        "travel_m": travel(steps),
                    }
                )
    return rows
