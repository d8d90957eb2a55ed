"""CPU cost per step of the `lookahead` planner against `masked`, and of `masked` as n grows.

    python benchmarks/planning.py [--counts 15 50 100] [--episodes 2] [--repeats 3] [--breakdown]

A gnn trained for 2 epochs on 200 states of 5 objects (as benchmarks/rollout.py) plays
`--episodes` episodes per object count (world=table_large, log=false) with each policy;
the figure is the rollout's CPU seconds over the steps its episodes took (expert caches
cold: the intermediate-pose scans a policy needs are its cost). Each rollout runs
`--repeats` times, the two policies alternating, and the least CPU time of each counts
(on a loaded machine a run's CPU time is inflated by its neighbours, never deflated).
Printed per count: masked and lookahead ms per step, their ratio and its range over the
repeats (lookahead's i-th over masked's i-th); then masked at the largest count over
masked at the smallest, with the load average. `--breakdown` also prints, per lookahead
rollout, the CPU ms per step inside the rollout's main calls (the clock adds about a
microsecond to each, so its ratios are a little above those of a plain run).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import pyarrow.parquet as pq  # noqa: E402

from pantry import keys  # noqa: E402
from pantry.cli.app import compose_config, to_schema  # noqa: E402
from pantry.dataset import write_dataset  # noqa: E402
from pantry.rollout.runner import rollout  # noqa: E402
from pantry.train.loop import train  # noqa: E402

POLICIES = ("masked", "lookahead")
# --breakdown: CPU seconds inside these calls (nested ones counted in both), per step
PARTS = {
    "solve": ("pantry.rollout.runner", None, "solve_scene"),
    "labels": ("pantry.rollout.expert_cache", "ExpertCache", "labels_of"),
    "decide": ("pantry.rollout.lookahead", "LookaheadPolicy", "decide"),
    "pose scans": ("pantry.rollout.expert_cache", "ExpertCache", "intermediate"),
    "model": ("pantry.rollout.policies", "ModelScorer", "probabilities"),
    "legality": ("pantry.rollout.legal", "LegalMoves", "moved"),
    "candidates": ("pantry.rollout.legal", "LegalMoves", "candidates_of"),
}


def clocked(parts: dict[str, float]) -> None:
    """Wrap the PARTS' functions so that their CPU time adds up in `parts` (for --breakdown)."""
    import importlib

    for name, (module, owner, attr) in PARTS.items():
        target = importlib.import_module(module)
        target = getattr(target, owner) if owner else target
        method = getattr(target, attr)

        def timed(*args, _method=method, _name=name, **kwargs):
            start = time.process_time()
            try:
                return _method(*args, **kwargs)
            finally:
                parts[_name] = parts.get(_name, 0.0) + time.process_time() - start

        setattr(target, attr, timed)


def tiny_run(root: Path) -> Path:
    data, run = root / "data", root / "run"
    write_dataset(
        data,
        to_schema(compose_config("generate", ["world=table_large", "n_graphs=200", "seed=5", f"out={data}"])),
    )
    train(to_schema(compose_config("train", [f"data={data}", f"out={run}", "epochs=2", "progress=false"])))
    return run


def per_step(run: Path, out: Path, policy: str, n: int, episodes: int) -> tuple[float, int]:
    """(CPU ms per step, steps) of one rollout."""
    overrides = [f"run={run}", f"policy={policy}", f"n_objects={n}", f"episodes={episodes}", "log=false"]
    overrides += ["world=table_large", f"out={out}", "progress=false"]
    cfg = to_schema(compose_config("rollout", overrides))
    start = time.process_time()
    rollout(cfg)
    seconds = time.process_time() - start
    steps = int(sum(pq.read_table(out / keys.EPISODES_FILE).column("steps").to_pylist()))
    return 1000 * seconds / max(steps, 1), steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--counts", type=int, nargs="+", default=[15, 50, 100])
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3, help="rollouts per policy and count, alternating")
    parser.add_argument(
        "--breakdown", action="store_true", help="also print lookahead's CPU ms per step by part"
    )
    args = parser.parse_args()
    parts: dict[str, float] = {}
    if args.breakdown:
        clocked(parts)
    with tempfile.TemporaryDirectory(prefix="pantry-planning-") as tmp:
        run = tiny_run(Path(tmp))
        cost: dict[tuple[str, int], float] = {}
        print(
            f"{'n':>4} {'masked ms/step':>15} {'lookahead ms/step':>18} {'steps':>12} {'lookahead/masked':>17}"
            f" {'range':>12}"
        )
        for n in args.counts:
            runs: dict[str, list[float]] = {policy: [] for policy in POLICIES}
            steps = {}
            for rep in range(args.repeats):
                for policy in POLICIES if rep % 2 == 0 else POLICIES[::-1]:
                    out = Path(tmp) / f"{policy}_{n}_{rep}"
                    parts.clear()
                    ms, steps[policy] = per_step(run, out, policy, n, args.episodes)
                    runs[policy].append(ms)
                    if args.breakdown and policy == "lookahead":
                        shown = ", ".join(f"{k} {1000 * v / steps[policy]:.2f}" for k, v in parts.items())
                        print(f"  n={n} repeat {rep}: lookahead {ms:.2f} ms/step; inside: {shown}")
            for policy in POLICIES:
                cost[policy, n] = min(runs[policy])
            ratio = cost["lookahead", n] / cost["masked", n]
            pairs = [a / b for a, b in zip(runs["lookahead"], runs["masked"], strict=True)]
            print(
                f"{n:>4} {cost['masked', n]:>15.2f} {cost['lookahead', n]:>18.2f} "
                f"{'/'.join(str(steps[p]) for p in POLICIES):>12} {ratio:>16.1f}x"
                f" {min(pairs):>5.1f}-{max(pairs):.1f}x"
            )
    load = " / ".join(f"{x:.1f}" for x in os.getloadavg())
    shown = ", ".join(f"{cost['lookahead', n] / cost['masked', n]:.1f}x at n={n}" for n in args.counts)
    print(f"lookahead / masked per step: {shown} (goal <= 5 at n=50); load average {load}")
    lo, hi = min(args.counts), max(args.counts)
    print(
        f"masked per step, n={hi} / n={lo}: {cost['masked', hi] / cost['masked', lo]:.2f} (goal <= 2 for 100 / 15)"
    )


if __name__ == "__main__":
    main()
