"""Closed-loop rollouts of several policies on the same scenes, at one object count, timed.

    .venv/bin/python scripts/closed_loop.py RUN N EPISODES POLICY[,POLICY...] OUT [log]

Each policy runs `pantry rollout run=RUN policy=P n_objects=N episodes=EPISODES
out=OUT/P_nN log=false log_start=0` (log=true with `log`) on scenes the expert solved
once for all of them (SceneMemo, as `pantry reproduce` does), with the run's world and
expert. Prints per policy: the wall time, success, steps / expert, illegal-move rate and
the outcomes other than solved; the outputs are the rollouts' own (metrics.json,
episodes.parquet).
"""

from __future__ import annotations

import json
import sys
import time

from pantry.config import PolicyConfig, RolloutConfig
from pantry.rollout.runner import SceneMemo, rollout
from pantry.rollout.trained_run import load_run


def main(argv: list[str]) -> None:
    run, n, episodes, policies, root = argv[0], int(argv[1]), int(argv[2]), argv[3].split(","), argv[4]
    log = len(argv) > 5 and argv[5] == "log"
    world, expert = load_run(run).world()

    def config(policy: str) -> RolloutConfig:
        return RolloutConfig(
            run=run, policy=PolicyConfig(name=policy), n_objects=n, episodes=episodes,
            out=f"{root}/{policy}_n{n}", progress=False, overwrite=True, log=log, log_start="0",
            world=world, expert=expert,
        )  # fmt: skip

    clock = time.perf_counter()
    memo = SceneMemo().fill(config(policies[0]))
    print(f"n={n} expert solves {episodes} scenes: {time.perf_counter() - clock:.1f} s", flush=True)
    for policy in policies:
        clock = time.perf_counter()
        m = rollout(config(policy), memo).metrics
        failures = {k: v for k, v in m["outcomes"].items() if k != "solved" and v}
        print(
            f"n={n} {policy:9s} {episodes} episodes {time.perf_counter() - clock:7.1f} s: "
            f"success {m['success_rate']:.4f}, steps/expert {m['mean_steps_ratio']:.4f}, "
            f"illegal {m['illegal_move_rate']:.4f}, failures {json.dumps(failures)}",
            flush=True,
        )


if __name__ == "__main__":
    main(sys.argv[1:])
