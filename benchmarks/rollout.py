"""Cost of a planning step of the gnn policies at n = 15, and the overhead of MCAP logging.

    python benchmarks/rollout.py [--run DIR] [--episodes 20] [--repeats 5]

Without --run it trains its own tiny gnn (2 epochs on 200 states of 5 objects) in
a temporary folder. Prints

- the median cost of one decision (features in, move out: the forward pass and
  the choice; for `masked` the legality of every move as well) over the states
  of expert episodes at n = 15, for the `model` and `masked` policies; the
  expert's caches are warm, so intermediate-pose scans are not in it (they are
  the world's cost, printed below with the expert's labels);
- the wall time of the same masked rollout with log=true and log=false, in
  interleaved repetitions, and their ratio (the logging overhead).

Goals: <= 200 us per masked step (issue 13), MCAP writing <= 3 % of a logged rollout in every
repeat (issue 24; each repeat's share is printed).
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import contextlib  # noqa: E402
import dataclasses  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402
from hydra.core.config_store import ConfigStore  # noqa: E402

from pantry import keys  # noqa: E402
from pantry.cli.app import compose_config, to_schema  # noqa: E402
from pantry.config import (  # noqa: E402
    STAGE_SCHEMAS,  # noqa: E402
    PolicyConfig,
    RolloutConfig,
)
from pantry.dataset import write_dataset  # noqa: E402
from pantry.expert import NoIntermediatePose, analyse, intermediate_pose, solve  # noqa: E402
from pantry.rollout.expert_cache import ExpertCache  # noqa: E402

try:  # the "before" column's pantry may predate the logs/ sub-package
    from pantry.rollout.logs import rollout_log as _log
except ImportError:  # pragma: no cover
    from pantry.rollout import log as _log
RolloutLogWriter, read_rollout_log = _log.RolloutLogWriter, _log.read_rollout_log
# an older pantry (the "before" column) has one writer, mcap's pure-Python one
MCAP_WRITERS = getattr(_log, "MCAP_WRITERS", {"python": None})
from pantry.rollout.runner import build_policy, resolve_config, rollout  # noqa: E402
from pantry.rollout.trained_run import TrainedRun  # noqa: E402
from pantry.train.loop import train  # noqa: E402
from pantry.world import Scene, apply_move, sample_scene  # noqa: E402

N_OBJECTS = 15


def tiny_run(root: Path) -> Path:
    """A gnn trained for 2 epochs on 200 states of 5 objects."""
    data, run = root / "data", root / "run"
    write_dataset(data, to_schema(compose_config("generate", ["n_graphs=200", "seed=5"])))
    train(to_schema(compose_config("train", [f"data={data}", f"out={run}", "epochs=2", "progress=false"])))
    return run


def expert_states(cfg: RolloutConfig, scenes: int) -> list[tuple[Scene, list[Scene]]]:
    """(scene, the states of its expert episode) for the first `scenes` scenes of the rollout seed."""
    out = []
    for k in range(scenes):
        scene = sample_scene(np.random.default_rng([cfg.seed, k]), N_OBJECTS, cfg.world)
        states, state = [], scene.copy()
        for step in solve(scene, cfg.expert.intermediate, cfg.expert.grid_step):
            states.append(state)
            state = apply_move(state, step.move.node, step.move.dest)
        out.append((scene, states))
    return out


def step_cost(cfg: RolloutConfig, run: TrainedRun, episodes: list, passes: int) -> dict[str, float]:
    """Median µs of one `decide` per policy, over every state and `passes` passes."""
    medians = {}
    for name in ("model", "masked"):
        policy = build_policy(dataclasses.replace(cfg, policy=PolicyConfig(name)), run)
        samples = []
        for scene, states in episodes:
            cache = ExpertCache(cfg.expert.intermediate, cfg.expert.grid_step)
            policy.reset(scene, np.random.default_rng(0))
            for state in states:
                policy.decide(state, cache)  # warm the cache: pose scans are not the policy's cost
            for _ in range(passes):
                for state in states:
                    start = time.process_time_ns()  # CPU time: other load stays out of it
                    policy.decide(state, cache)
                    samples.append(time.process_time_ns() - start)
        medians[name] = float(np.median(samples)) / 1e3
    return medians


def world_costs(cfg: RolloutConfig, episodes: list) -> dict[str, float]:
    """Median µs of the expert's labels and of an intermediate-pose scan, per state."""
    labels, poses = [], []
    for _, states in episodes:
        for state in states[:6]:
            start = time.process_time_ns()
            analyse(state)
            labels.append(time.process_time_ns() - start)
            node = int(np.argmax(state.free()))
            start = time.process_time_ns()
            with contextlib.suppress(NoIntermediatePose):  # a scan that finds nothing costs the same
                intermediate_pose(state, node, cfg.expert.intermediate, cfg.expert.grid_step)
            poses.append(time.process_time_ns() - start)
    return {"labels": float(np.median(labels)) / 1e3, "pose": float(np.median(poses)) / 1e3}


class WriterClock:
    """CPU seconds spent inside RolloutLogWriter's calls (the writer's share of a logged rollout).

    Each timed call also pays for the clock itself: `time.process_time` is a system call
    (about 1.2 us here), and about one call's worth lands between a start and its end.
    `calls` counts the timed calls so that `own_cost` can take that back out.
    """

    METHODS = ("__enter__", "__exit__", "write_header", "write_step", "write_outcome")

    def __init__(self) -> None:
        self.seconds = 0.0
        self.calls = 0
        self._saved = {name: getattr(RolloutLogWriter, name) for name in self.METHODS}

    def __enter__(self) -> WriterClock:
        for name, method in self._saved.items():
            setattr(RolloutLogWriter, name, self._timed(method))
        return self

    def __exit__(self, *exc: object) -> None:
        for name, method in self._saved.items():
            setattr(RolloutLogWriter, name, method)

    def _timed(self, method):
        def timed(*args, **kwargs):
            self.calls += 1
            start = time.process_time()
            try:
                return method(*args, **kwargs)
            finally:
                self.seconds += time.process_time() - start

        return timed

    @staticmethod
    def own_cost(calls: int = 100_000) -> tuple[float, float]:
        """(seconds counted inside, seconds in all) per timed call of a method that does nothing."""

        class Nothing:
            def write_step(self) -> None:
                pass

        clock = WriterClock()  # not entered: the writer's methods stay as they are
        step = clock._timed(Nothing.write_step)
        nothing = Nothing()
        start = time.process_time()
        for _ in range(calls):
            step(nothing)
        return clock.seconds / calls, (time.process_time() - start) / calls


def logging_overhead(run: Path, root: Path, episodes: int, repeats: int) -> dict[str, list[float]]:
    """CPU seconds of the same masked rollout with and without its MCAP log, interleaved.

    CPU time of this process, not wall time, so that other work on the machine does
    not land on one side of the ratio. "writer" is the part of each logged rollout
    spent inside the log writer's calls.
    """
    times: dict[str, list[float]] = {"log": [], "no log": [], "writer": [], "calls": []}
    for rep in range(repeats):
        for log in (True, False) if rep % 2 == 0 else (False, True):
            overrides = [f"run={run}", "policy=masked", f"n_objects={N_OBJECTS}", f"episodes={episodes}"]
            overrides += [f"log={str(log).lower()}", f"out={root}/log_{log}", "progress=false"]
            if "overwrite" in RolloutConfig.__dataclass_fields__:  # an older pantry rewrote OUT freely
                overrides.append("overwrite=true")
            cfg = to_schema(compose_config("rollout", overrides))
            with WriterClock() as clock:
                start = time.process_time()
                rollout(cfg)
                elapsed = time.process_time() - start
            times["log" if log else "no log"].append(elapsed)
            if log:
                times["writer"].append(clock.seconds)
                times["calls"].append(clock.calls)
    return times


def writer_cost(path: Path, root: Path, repeats: int = 5) -> tuple[dict[str, float], int]:
    """({writer: CPU µs per step}, steps) of writing the episodes of log `path` again, per MCAP writer.

    The same records through RolloutLogWriter with foxglove-sdk's Rust writer and
    with the pure-Python `mcap` writer, interleaved, best of `repeats`; both files
    must read back as the same episodes.
    """
    log = read_rollout_log(path)
    steps = sum(len(e.steps) for e in log.episodes)
    best = dict.fromkeys(MCAP_WRITERS, float("inf"))
    for _ in range(repeats):
        for kind in MCAP_WRITERS:
            start = time.process_time()
            choice = {"mcap_writer": kind} if len(MCAP_WRITERS) > 1 else {}
            with RolloutLogWriter(
                root / f"again_{kind}.mcap",
                config_yaml=log.config_yaml or "",
                provenance=log.provenance,
                **choice,
            ) as w:
                for e in log.episodes:
                    w.write_header(e.header)
                    for step in e.steps:
                        w.write_step(step)
                    w.write_outcome(e.outcome)
            best[kind] = min(best[kind], time.process_time() - start)
    for kind in MCAP_WRITERS:
        again = read_rollout_log(root / f"again_{kind}.mcap")
        assert again.episodes == log.episodes, f"the {kind} writer's log reads back differently"
    return {kind: seconds / steps * 1e6 for kind, seconds in best.items()}, steps


def episode_cost(path: Path, root: Path, repeats: int = 9) -> dict[str, float]:
    """CPU µs per episode that the default writer spends whatever the episode's length.

    The episodes of log `path` written again with none of their steps ("episode": the
    header, its goals, the outcome and the chunk's flush) and with only their first
    step ("first step": that step's scene is built whole), best of `repeats`.
    """
    log = read_rollout_log(path)

    def seconds(k: int) -> float:
        best = float("inf")
        for _ in range(repeats):
            start = time.process_time()
            with RolloutLogWriter(root / "again_k.mcap", config_yaml="", provenance={}) as w:
                for e in log.episodes:
                    w.write_header(e.header)
                    for step in e.steps[:k]:
                        w.write_step(step)
                    w.write_outcome(e.outcome)
            best = min(best, time.process_time() - start)
        return best / len(log.episodes) * 1e6

    bare, one = seconds(0), seconds(1)
    return {"episode": bare, "first step": one - bare}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, help="a `pantry train` folder (default: train a tiny gnn)")
    parser.add_argument("--episodes", type=int, default=20, help="episodes per logging-overhead rollout")
    parser.add_argument("--repeats", type=int, default=6, help="rollouts per logging setting")
    parser.add_argument("--scenes", type=int, default=20, help="expert episodes whose states time a step")
    parser.add_argument("--passes", type=int, default=10, help="timed passes over those states")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    torch.set_num_threads(1)
    if "rollout" not in STAGE_SCHEMAS:  # until pantry.config lists the stage
        ConfigStore.instance().store(name="rollout_schema", node=RolloutConfig)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        run_dir = args.run or tiny_run(root)
        overrides = [f"run={run_dir}", "policy=masked", f"n_objects={N_OBJECTS}"]
        cfg, run = resolve_config(to_schema(compose_config("rollout", overrides)))
        episodes = expert_states(cfg, args.scenes)
        n_states = sum(len(s) for _, s in episodes)
        steps = step_cost(cfg, run, episodes, args.passes)
        world = world_costs(cfg, episodes)
        print(
            f"{run.model_config.name} from {run_dir}; n = {N_OBJECTS}; {n_states} states x {args.passes} passes"
        )
        for name, us in steps.items():
            goal = "   goal <= 200 us" if name == "masked" else ""
            print(f"  {name:<7} decision (features in, move out)  median {us:7.1f} us{goal}")
        print(f"  expert labels (analyse), per state     median {world['labels']:7.1f} us")
        print(
            f"  intermediate-pose scan ({cfg.expert.intermediate}), per call median {world['pose']:7.1f} us"
        )
        times = logging_overhead(run_dir, root, args.episodes, args.repeats)
        logged, unlogged = float(np.median(times["log"])), float(np.median(times["no log"]))
        writer = float(np.median(times["writer"]))
        print(
            f"masked rollout, {args.episodes} episodes at n = {N_OBJECTS}, {args.repeats} interleaved repeats "
            f"(CPU s): log=true {logged:.3f}, log=false {unlogged:.3f}"
        )
        print(f"  logging overhead {100 * (logged / unlogged - 1):+.1f} % (log=true / log=false - 1)")
        inside, per_call = WriterClock.own_cost()
        calls = float(np.median(times["calls"]))
        print(
            f"  MCAP writing share of a logged rollout {100 * writer / logged:.1f} % as timed, "
            f"{100 * (writer - calls * inside) / (logged - calls * per_call):.1f} % without the clock's "
            f"own {inside * 1e6:.2f} us in each of {calls:.0f} timed calls   goal <= 3 % in every repeat"
        )
        shares = [100 * w / t for w, t in zip(times["writer"], times["log"], strict=True)]
        print(
            f"  MCAP writing share in each of the {len(shares)} logged rollouts: "
            + ", ".join(f"{share:.1f} %" for share in shares)
            + f" (max {max(shares):.1f} %; load average {' / '.join(f'{x:.1f}' for x in os.getloadavg())})"
        )
        per_step, n_steps = writer_cost(root / "log_True" / keys.ROLLOUT_MCAP, root)
        print(
            f"  the writer alone, CPU us per step ({n_steps} steps; unlogged rollout step "
            f"{unlogged / n_steps * 1e6:.1f} us):"
        )
        for kind, us in per_step.items():
            print(f"    {kind:<6} {us:6.1f} us")
        if "rust" in per_step:
            ratio = per_step["rust"] / per_step["python"]
            print(f"  rust / python writer: {ratio:.2f} (the same episodes read back from both)")
        fixed = episode_cost(root / "log_True" / keys.ROLLOUT_MCAP, root)
        print(
            f"  the writer's fixed CPU per episode ({n_steps / args.episodes:.0f} steps an episode here): "
            f"header, goals, outcome and flush {fixed['episode']:.0f} us, the first step's whole scene "
            f"{fixed['first step']:.0f} us"
        )


if __name__ == "__main__":
    main()
