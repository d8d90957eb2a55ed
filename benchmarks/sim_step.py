"""Time one step of the simulated loop (render + perception + planning + arm) at n objects.

    .venv/bin/python benchmarks/sim_step.py [N_OBJECTS] [EPISODES] [OVERRIDES...]   (default: executor=arm world=sim)

Prints the mean seconds per step of each part, as the rollout's sim_timing.json
records them, and the success and failure counts of the same episodes.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

from pantry.cli.app import compose_config, to_schema
from pantry.rollout.runner import rollout
from pantry.rollout.sim_metrics import TIMING_FILE


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 15
    episodes = int(sys.argv[2]) if len(sys.argv) > 2 else 1
    extra = sys.argv[3:] or ["executor=arm", "world=sim"]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "sim"
        overrides = ["perception=camera", f"n_objects={n}", f"episodes={episodes}", f"out={out}"]
        cfg = to_schema(compose_config("rollout", [*overrides, "progress=false", "log=false", *extra]))
        summary = rollout(cfg)
        timing = json.loads((out / TIMING_FILE).read_text())
    print(
        f"n={n}, {timing['steps']} steps: "
        + ", ".join(f"{k} {v:.3f}" for k, v in timing.items() if k.endswith("_s"))
    )
    m = summary.metrics
    print(
        f"success {m['success_rate']:.0%}, failures {m['sim']['failures']}, unstable scenes skipped {m['sim']['scenes_unstable']}"
    )


if __name__ == "__main__":
    main()
