"""Time one step of the simulated loop (render + perception + planning + arm) at n objects.

    .venv/bin/python benchmarks/sim_step.py [N_OBJECTS] [EPISODES] [OVERRIDES...]   (default: executor=arm world=sim)

Prints the mean seconds per step of each part, as the rollout's sim_timing.json
records them (wall time: under other jobs' load it grows), the process's CPU seconds
per step (the whole rollout's, setup included, on one thread: OMP_NUM_THREADS=1 and
torch's one thread), and the same episodes' success on the simulator's verdict, false
successes, failures, and perception's pose and yaw error against the simulator. With recovery (issue 20) it also prints the retries and the
failed moves by reason.
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
import time
from pathlib import Path

from pantry.cli.app import compose_config, to_schema
from pantry.rollout.runner import rollout
from pantry.sim.loop_metrics import TIMING_FILE


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 15
    episodes = int(sys.argv[2]) if len(sys.argv) > 2 else 1
    extra = sys.argv[3:] or ["executor=arm", "world=sim"]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "sim"
        overrides = ["perception=camera", f"n_objects={n}", f"episodes={episodes}", f"out={out}"]
        cfg = to_schema(compose_config("rollout", [*overrides, "progress=false", "log=false", *extra]))
        cpu = time.process_time()
        summary = rollout(cfg)
        cpu = time.process_time() - cpu
        timing = json.loads((out / TIMING_FILE).read_text())
    print(
        f"n={n}, {timing['steps']} steps: "
        + ", ".join(f"{k} {v:.3f}" for k, v in timing.items() if k.endswith("_s"))
        + f"; CPU {cpu / max(timing['steps'], 1):.3f} s a step"
    )
    m = summary.metrics
    sim = m["sim"]
    print(
        f"success {m['success_rate']:.0%} (believed {sim['belief_success_rate']:.0%}, false successes "
        f"{sim['false_successes']}), failures {sim['failures']}, unstable scenes skipped {sim['scenes_unstable']}"
    )
    counts = lambda d: {k: v for k, v in d.items() if v}  # noqa: E731
    print(
        f"episodes failed by {counts(sim['failures'])}, outcomes {counts(sim['outcomes'])}; failed moves "
        f"{counts(sim['move_failures'])}, retries {sim['retries']}, recovered {sim['recovered']}"
    )
    pose, yaw = sim.get("pose_error") or {}, sim.get("yaw_error") or {}
    if pose:
        print(
            "pose error p50 / p99 / max (mm): "
            + " / ".join(f"{1000 * pose[q]:.1f}" for q in ("p50", "p99", "max"))
            + (f"; yaw error p50 {math.degrees(yaw['p50']):.2f} deg" if yaw else "")
        )


if __name__ == "__main__":
    main()
