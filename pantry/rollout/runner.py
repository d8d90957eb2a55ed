"""The closed loop (the paper's section 3.2 iterative planner): observe, choose one move, apply, repeat.

    summary = rollout(config)   # writes OUT/rollouts.mcap, OUT/episodes.parquet, OUT/metrics.json

Scene k of a rollout is drawn from `numpy.random.default_rng([seed, k])`, so it
depends on nothing but the seed and k, and every policy meets the same scenes
(results pair up episode by episode). A scene the expert cannot solve (no
intermediate pose) is skipped for every policy alike and counted. An episode ends
when the scene is solved, when the policy makes an illegal move (`model` only),
or when the step budget is spent; a policy that finds no move at all in a state
would stay there until the budget ran out, so that ends it at once as `no_move`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from omegaconf import OmegaConf

from pantry import __version__, keys
from pantry.config import MODEL_POLICIES, RolloutConfig
from pantry.errors import PantryError
from pantry.expert import Move, NoIntermediatePose, Step, solve
from pantry.expert.batch import solve_batch
from pantry.outputs import commit_output
from pantry.progress import Progress
from pantry.provenance import provenance as process_provenance
from pantry.rollout import records
from pantry.rollout.expert_cache import ExpertCache
from pantry.rollout.logs.rollout_log import RolloutLogWriter, resolve_log_start
from pantry.rollout.outputs import RolloutSummary, content_config, prepare_out, write_outputs
from pantry.rollout.policies import Decision, ModelScorer, Policy
from pantry.rollout.policy_choice import make_policy
from pantry.rollout.results import EpisodeResult
from pantry.rollout.trained_run import TrainedRun, load_run
from pantry.world import Scene, apply_move, sample_scene
from pantry.world.sampling import sample_scenes_seeded

if TYPE_CHECKING:  # pybullet loads only for a simulated rollout
    from pantry.sim.loop import SimWorld

RANDOM_STREAM = 1  # the random policy's choices in scene k: default_rng([seed, k, RANDOM_STREAM])
SIM_STREAM = 2  # depth noise and dropout in scene k: default_rng([seed, k, SIM_STREAM])
MIN_SCENES_FOR_SKIP_CHECK = 20  # judge the skip rate only once it means something
# A move the policy called legal was checked by it (pantry.rollout.legal, intermediate.qualifying),
# so the transition does not check it again (a tenth of a random rollout's step at n = 15);
# with this set in the environment (the tests set it), it does, and an illegal one raises.
CHECK_MOVES_ENV = "PANTRY_CHECK_MOVES"


@dataclass
class Solved:
    """Scene k of a rollout seed, the expert's solution (None: it has none) and its expert cache."""

    scene: Scene
    solution: list[Step] | None
    expert: ExpertCache | None


class SceneMemo:
    """Solved scenes shared by the rollouts of several policies in one process.

    Scene k depends only on the seed, the object count, the world and the expert,
    so every policy meets the same scenes: solving each once serves them all. The
    expert cache of a scene (labels and intermediate poses by state, pure functions
    of the poses) is shared as well, so a state that several policies visit is
    labelled once.
    """

    def __init__(self) -> None:
        self._solved: dict[tuple, Solved] = {}

    def get(self, cfg: RolloutConfig, k: int) -> Solved:
        key = _memo_key(cfg, k)
        solved = self._solved.get(key)
        if solved is None:
            solved = self._solved[key] = solve_scene(cfg, k)
        return solved

    def fill(self, cfg: RolloutConfig) -> SceneMemo:
        """Solve the scenes `cfg`'s episodes start from (as the rollout resolves it), ahead of
        the rollouts: a memo sent to several processes spares each of them the solving.

        The scenes are solved side by side (`solve_scenes`), as many at a time as episodes
        are still missing, until there are enough or too many were skipped."""
        cfg, _ = resolve_config(cfg)
        drawn = solvable = 0
        while solvable < cfg.episodes:
            if drawn >= MIN_SCENES_FOR_SKIP_CHECK and drawn - solvable > cfg.max_skip_fraction * drawn:
                break  # the stream below says so
            ks = range(drawn, drawn + cfg.episodes - solvable)
            for k, solved in zip(ks, solve_scenes(cfg, ks), strict=True):
                self._solved.setdefault(_memo_key(cfg, k), solved)
                solvable += solved.solution is not None
            drawn += len(ks)
        for _ in zip(range(cfg.episodes), SceneStream(cfg, self)):
            pass
        return self


def _memo_key(cfg: RolloutConfig, k: int) -> tuple:
    return (cfg.seed, cfg.n_objects, repr(cfg.world), repr(cfg.expert), _stack_rule(cfg), k)


def solve_scene(cfg: RolloutConfig, k: int) -> Solved:
    """Scene k of `cfg`'s seed, solved by the expert (DESIGN.md section 3)."""
    rng = np.random.default_rng([cfg.seed, k])
    scene = sample_scene(rng, cfg.n_objects, cfg.world, *_stack_rule(cfg))
    try:
        solution = solve(scene, cfg.expert.intermediate, cfg.expert.grid_step)
    except NoIntermediatePose:
        return Solved(scene, None, None)
    return Solved(scene, solution, ExpertCache(cfg.expert.intermediate, cfg.expert.grid_step, solution))


def solve_scenes(cfg: RolloutConfig, ks: range) -> list[Solved]:
    """`solve_scene(cfg, k)` for every k of `ks`: the scenes sampled and solved side by side
    (`sample_scenes_seeded`, `solve_batch`: a scene's rows never depend on the others', so
    each scene and its steps are those it has alone)."""
    if not ks:
        return []
    seeds = [[cfg.seed, k] for k in ks]  # scene k's generator, as in solve_scene
    scenes = sample_scenes_seeded(seeds, cfg.n_objects, cfg.world, *_stack_rule(cfg))
    table = scenes[0].table
    episodes = solve_batch(
        np.stack([s.sizes for s in scenes]),
        np.stack([s.pos for s in scenes]),
        np.stack([s.goal for s in scenes]),
        table,
        cfg.expert.intermediate,
        cfg.expert.grid_step,
    )
    ends = np.cumsum(episodes.lengths)
    solved = []
    for b, scene in enumerate(scenes):
        if episodes.dropped[b]:
            solved.append(Solved(scene, None, None))
            continue
        rows = range(ends[b] - episodes.lengths[b], ends[b])
        solution = [
            Step(
                episodes.pos[r],
                episodes.labels[r],
                Move(int(episodes.node[r]), int(episodes.kind[r]), episodes.dest[r]),
            )
            for r in rows
        ]
        solved.append(
            Solved(scene, solution, ExpertCache(cfg.expert.intermediate, cfg.expert.grid_step, solution))
        )
    return solved


def _stack_rule(cfg: RolloutConfig) -> tuple[float, bool]:
    """(stack_inset, stack_within) of sampled stacks: the simulator's deviations (docs/sim.md), else none."""
    return (cfg.sim.stack_inset, cfg.sim.stack_within) if cfg.simulated else (0.0, False)


@dataclass
class SceneStream:
    """Scenes for the episodes, in order, skipping those the expert cannot solve."""

    cfg: RolloutConfig
    memo: SceneMemo | None = None
    drawn: int = 0
    skipped: int = 0

    def __iter__(self) -> Iterator[tuple[int, Scene, list[Step], ExpertCache]]:
        cfg = self.cfg
        while True:
            k = self.drawn
            self.drawn += 1
            solved = self.memo.get(cfg, k) if self.memo is not None else solve_scene(cfg, k)
            if solved.solution is None:
                self.skipped += 1
                judged = self.drawn >= MIN_SCENES_FOR_SKIP_CHECK
                if judged and self.skipped > cfg.max_skip_fraction * self.drawn:
                    raise PantryError(
                        f"the table is too crowded for {cfg.n_objects} objects: {self.skipped} of "
                        f"{self.drawn} scenes had no intermediate pose (limit {cfg.max_skip_fraction:.0%}); "
                        "use fewer objects or a larger table"
                    ) from None
                continue
            yield k, solved.scene, solved.solution, solved.expert


def run_episode(
    episode: int,
    scene: Scene,
    solution: list[Step],
    policy: Policy,
    cfg: RolloutConfig,
    rng: np.random.Generator,
    log: RolloutLogWriter | None,
    scene_index: int = 0,
    world: SimWorld | None = None,
    expert: ExpertCache | None = None,
) -> EpisodeResult:
    """Run `policy` on `scene` until solved, an illegal move, or the step budget; log every state.

    `expert` is the scene's expert cache (shared by the policies of a SceneMemo); by
    default a fresh one from `solution`.
    """
    if expert is None:
        expert = ExpertCache(cfg.expert.intermediate, cfg.expert.grid_step, solution)
    result = EpisodeResult(episode, scene_index, False, 0, len(solution), 0, "step_budget")
    # Labels go to the log, and for a model to the agreement metric; otherwise skip them.
    want_labels = log is not None or policy.uses_model or policy.name == "expert"
    # Without the simulator nothing but the log and the metric reads a state's labels, so the
    # states are kept and labelled together at the episode's end (one batched call, not one per
    # step), and their steps are written then: the log gets the same calls in the same order.
    later: list[tuple[np.ndarray, Decision]] | None = [] if world is None else None
    if log is not None:
        log.write_header(_header(episode, scene, policy.name, cfg.seed))
    policy.reset(scene, rng)
    state = scene.copy()
    if world is not None:
        world.reset(scene, [cfg.seed, scene_index, SIM_STREAM])
    seen, looped = {state.pos.round(6).tobytes()}, False  # a state that comes back is a loop
    checked = bool(os.environ.get(CHECK_MOVES_ENV))
    while True:
        if world is not None:  # the policy sees what the robot believes, measured anew each step
            state = world.observe(state)
            if len(world.lost):  # an object no view has shown: nothing to plan on
                result.reason = keys.OUTCOME_NOT_FOUND
                break
        if state.solved():
            result.success, result.reason = True, "solved"
            break
        if result.steps >= cfg.step_budget:
            result.reason = "loop" if looped else "step_budget"
            break
        labels = expert.labels(state) if want_labels and later is None else None
        clock = time.perf_counter()
        decision = policy.decide(state, expert)
        planning = time.perf_counter() - clock
        if decision is None:  # no legal move at all: the state would stay put until the budget ran out
            result.reason = "no_move"
            break
        if later is not None:
            later.append((state.pos, decision))
        else:
            _score_and_log(result, log, episode, result.steps, state.pos, labels, decision)
            if log is not None:
                _log_observation(log, world, episode, result.steps)
        result.steps += 1
        if not decision.legal:
            result.illegal_moves += 1
            result.reason = "illegal_move"
            break
        if world is not None:
            parking = state if decision.kind == keys.INTERMEDIATE else None  # the arm may park elsewhere
            failed = world.execute(decision.node, decision.dest, planning, parking)
            if log is not None:
                log.write_gripper(episode, result.steps - 1, *world.path)
            if world.stats.sim_time > cfg.sim.time_budget * scene.n:
                result.reason = keys.OUTCOME_TIME_BUDGET
                world.stats.failure = failed
                break
            if failed:
                if not _recoverable(failed) or world.stats.retries >= cfg.sim.retries:
                    result.reason = keys.OUTCOME_MOVE_FAILED  # world.stats.failure says why
                    world.stats.failure = failed
                    break
                world.stats.retries += 1  # look again, and let the policy plan from what is seen
                continue
        dest = decision.dest if world is None else world.placed
        # a refusal here is a bug: it raises; where the arm placed it, it is always checked
        state = apply_move(state, decision.node, dest, check=checked or world is not None)
        key = state.pos.round(6).tobytes()
        looped = looped or key in seen
        seen.add(key)
    if world is not None:  # the settled simulator decides, whatever the robot believes
        believed = result.success
        result.success = world.finish(state)
        if result.success:
            result.reason = "solved"
        elif believed:
            result.reason = keys.OUTCOME_OFF_GOAL
        result.sim = world.stats
    final = log is not None and result.reason != "illegal_move"  # a refused move left the last state as is
    last = None  # the final state's labels
    if later is not None and want_labels:
        positions = [pos for pos, _ in later] + ([state.pos] if final else [])
        labels_of = expert.labels_of(scene, positions)
        for step, ((pos, decision), labels) in enumerate(zip(later, labels_of)):
            _score_and_log(result, log, episode, step, pos, labels, decision)
        last = labels_of[-1] if final else None
    elif final:
        last = expert.labels(state)
    if log is not None:
        if final:
            log.write_step(records.StepRecord(episode, result.steps, state.pos, last))
            _log_observation(log, world, episode, result.steps)
        log.write_outcome(
            records.Outcome(
                episode,
                result.success,
                result.steps,
                result.expert_steps,
                result.illegal_moves,
                result.reason,
            )
        )
    return result


def _recoverable(reason: str) -> bool:
    """Whether a failed move is worth a fresh look and a new plan: something moved in the world
    (or was not seen). A refused plan (collision, unreachable) moved nothing: the same belief
    would give the same plan."""
    return reason.split(" ")[0] not in (keys.SIM_COLLISION, keys.SIM_UNREACHABLE)


def _score_and_log(
    result: EpisodeResult,
    log: RolloutLogWriter | None,
    episode: int,
    step: int,
    pos: np.ndarray,
    labels: np.ndarray | None,
    decision: Decision,
) -> None:
    """Add a decided state to the model's agreement with the expert and write its step to the log."""
    if decision.probs is not None and labels is not None:
        result.nodes_scored += len(labels)
        result.nodes_agreed += int(np.count_nonzero(decision.probs.argmax(axis=1) == labels))
    if log is not None:
        move = records.Move(decision.node, decision.kind, decision.dest)
        log.write_step(records.StepRecord(episode, step, pos, labels, decision.probs, move, decision.legal))


def _log_observation(log: RolloutLogWriter, world: SimWorld | None, episode: int, step: int) -> None:
    """What the simulated robot saw in the state just logged, when it looked at that state."""
    obs = None if world is None else world.observation(episode, step)
    if obs is not None:
        log.write_observation(obs)


def _header(episode: int, scene: Scene, policy: str, seed: int) -> records.EpisodeHeader:
    t = scene.table
    return records.EpisodeHeader(
        episode,
        seed,
        scene.n,
        policy,
        scene.object_types,
        scene.sizes,
        scene.pos,
        scene.goal,
        records.Table(t.width, t.depth, t.staging_depth),
    )


def build_policy(cfg: RolloutConfig, run: TrainedRun | None) -> Policy:
    """The configured policy, with the run's network for the model policies."""
    scorer = None
    if cfg.policy.name in MODEL_POLICIES:
        assert run is not None  # RolloutConfig requires a run for these
        model_cfg = run.model_config
        if model_cfg.name == "mlp" and model_cfg.n_objects != cfg.n_objects:
            raise PantryError(
                f"run {str(run.path)!r} is an mlp built for exactly {model_cfg.n_objects} objects; "
                f"it cannot plan scenes of n_objects={cfg.n_objects}"
            )
        min_gap = cfg.world.min_gap if model_cfg.include_world else None
        scorer = ModelScorer(run.model, model_cfg.include_sizes, min_gap)
    return make_policy(cfg.policy.name, scorer)


def resolve_config(cfg: RolloutConfig) -> tuple[RolloutConfig, TrainedRun | None]:
    """The config as the rollout runs it (the run's world and expert where asked) and the run."""
    if not cfg.run:
        return cfg, None
    run = load_run(cfg.run)
    if cfg.world_from_run:
        world, expert = run.world()
        cfg = dataclasses.replace(cfg, world=world, expert=expert)
    model = run.model_config
    model.check_world(cfg.world, f"run {str(run.path)!r} (model={model.name})", "the rollout's world")
    return cfg, run


def provenance(cfg: RolloutConfig, run: TrainedRun | None) -> dict[str, str]:
    """The log's metadata record: what made these episodes (no clock, no host: same run, same bytes)."""
    made_by = process_provenance()
    facts = {
        "pantry_version": __version__,
        "torch_version": torch.__version__,
        "command": made_by["command"],
        "overrides": json.dumps(made_by["overrides"]),
        "experiment": made_by["experiment"],
        "git_commit": str(made_by["git_commit"] or ""),
        "git_dirty": "" if made_by["git_dirty"] is None else str(made_by["git_dirty"]).lower(),
        "policy": cfg.policy.name,
        "seed": str(cfg.seed),
        "n_objects": str(cfg.n_objects),
        "episodes": str(cfg.episodes),
    }
    if run is not None:
        facts |= {
            "run": str(cfg.run),
            "model": run.model_config.name,
            "checkpoint": str(run.path / keys.CHECKPOINT_FILE),
            "checkpoint_sha256": run.checkpoint_sha256,
        }
    return facts


def logged_config(cfg: RolloutConfig) -> dict:
    """The resolved config the log carries; the simulator's keys only when the loop uses it.

    Without them a plain rollout's log is byte for byte what it was before pantry.sim existed.
    """
    config = dataclasses.asdict(cfg)
    if not cfg.simulated:
        for key in ("perception", "executor", "sim"):
            config.pop(key)
    return config


def rollout(cfg: RolloutConfig, memo: SceneMemo | None = None) -> RolloutSummary:
    """Run `cfg.episodes` episodes of the configured policy and write OUT's three files.

    `memo` shares solved scenes (and their expert caches) with other rollouts of this
    process or shipped to several (`SceneMemo.fill`); the results are the same with or without it.
    """
    torch.set_num_threads(cfg.threads)
    cfg, run = resolve_config(cfg)
    # The clock is read once, and the value goes into the logged config: rerunning it
    # reproduces the log byte for byte.
    cfg = dataclasses.replace(cfg, log_start=str(resolve_log_start(cfg.log_start)))
    policy = build_policy(cfg, run)
    out = prepare_out(cfg)
    config_yaml = OmegaConf.to_yaml(OmegaConf.create(logged_config(cfg)))
    scenes = SceneStream(cfg, memo)
    world = None
    if cfg.simulated:
        from pantry.sim.loop import SimWorld

        world = SimWorld(cfg)
    episodes = scenes if world is None else _standing(scenes, world)
    results: list[EpisodeResult] = []
    desc = f"rollout {policy.name} n={cfg.n_objects}"
    bar = Progress(cfg.episodes, desc, "episodes", cfg.progress)
    # All three files go into OUT's staging folder and replace OUT together at the end.
    with commit_output(out, "rollout", overwrite=cfg.overwrite, config=content_config(cfg)) as staging:
        log = None
        if cfg.log:
            facts = provenance(cfg, run)
            log = RolloutLogWriter(
                staging / keys.ROLLOUT_MCAP,
                config_yaml=config_yaml,
                provenance=facts,
                start_ns=int(cfg.log_start),
                step_ns=round(cfg.log_step_seconds * 1e9),
                sim=cfg.simulated,
                scene_text=cfg.scene_text,
            )
        with log or contextlib.nullcontext():
            for episode, (k, scene, solution, expert) in zip(range(cfg.episodes), episodes):
                rng = np.random.default_rng([cfg.seed, k, RANDOM_STREAM])
                results.append(run_episode(episode, scene, solution, policy, cfg, rng, log, k, world, expert))
                bar.update(success=f"{np.mean([r.success for r in results]):.2f}")
        bar.close()
        if world is not None:
            world.close()
        unstable = getattr(episodes, "unstable", None)
        summary = write_outputs(staging, cfg, results, scenes.skipped, run, unstable)
    return RolloutSummary(out, summary.metrics, summary.inputs)


class _standing:
    """The scene stream less the scenes whose expert path or goal would fall over (counted)."""

    def __init__(self, scenes: SceneStream, world: SimWorld) -> None:
        self.scenes, self.unstable = scenes, 0

    def __iter__(self) -> Iterator[tuple[int, Scene, list[Step], ExpertCache]]:
        from pantry.sim.loop import physically_stable

        for k, scene, solution, expert in self.scenes:
            if physically_stable(scene, solution):
                yield k, scene, solution, expert
            else:
                self.unstable += 1
