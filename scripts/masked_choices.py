"""Where the masked policy's extra steps come from: each of its moves set against the expert's
labels of the state it was made in.

    .venv/bin/python scripts/masked_choices.py RUN N EPISODES [POLICY]

Runs `policy=masked` (or POLICY) as scripts/closed_loop.py does (the run's world, the expert
solving each scene once) and sorts every move by the chosen object's true label: a goal move
of a `target` object (the expert's kind of move), a goal move of another, a parking of an
`intermediate` object while some object is `target` (the expert would place first), one
while none is (as the expert), a parking of a `leave` or a `target` object. Prints the counts,
the extra steps over the expert's, and for the parkings made while a target was open, the
probabilities that decided them (the parked object's `intermediate`, the best `target`).
"""

from __future__ import annotations

import sys
from collections import Counter

import numpy as np

from pantry import keys
from pantry.config import PolicyConfig, RolloutConfig
from pantry.rollout import runner
from pantry.rollout.trained_run import load_run

KIND = {keys.TARGET: "goal move", keys.INTERMEDIATE: "parking"}


def main(argv: list[str]) -> None:
    run, n, episodes = argv[0], int(argv[1]), int(argv[2])
    policy_name = argv[3] if len(argv) > 3 else "masked"
    world, expert = load_run(run).world()
    cfg = RolloutConfig(
        run=run, policy=PolicyConfig(name=policy_name), n_objects=n, episodes=episodes,
        out=f"/tmp/masked_choices_{policy_name}_n{n}_e{episodes}", progress=False, overwrite=True, log=False,
        log_start="0", world=world, expert=expert,
    )  # fmt: skip
    moves: Counter[str] = Counter()
    margins: list[tuple[float, float]] = []
    build = runner.build_policy

    def recording(cfg_, run_):
        policy = build(cfg_, run_)
        decide = policy.decide

        def wrapped(scene, cache):
            decision = decide(scene, cache)
            if decision is not None:
                labels = cache.labels(scene)
                true = keys.LABEL_NAMES[int(labels[decision.node])]
                open_target = bool((labels == keys.TARGET).any())
                what = f"{KIND[decision.kind]} of a {true} object"
                if decision.kind == keys.INTERMEDIATE and true == "intermediate":
                    what += " while a target is open" if open_target else " (no target open)"
                    if open_target and decision.probs is not None:
                        p = decision.probs
                        margins.append((float(p[decision.node, keys.INTERMEDIATE]),
                                        float(p[labels == keys.TARGET, keys.TARGET].max())))  # fmt: skip
                moves[what] += 1
            return decision

        policy.decide = wrapped
        return policy

    runner.build_policy = recording
    summary = runner.rollout(cfg)
    m = summary.metrics
    print(f"{policy_name} n={n}, {episodes} episodes: success {m['success_rate']:.4f}, steps / expert "
          f"{m['mean_steps_ratio']:.4f}")  # fmt: skip
    total = sum(moves.values())
    for what, count in moves.most_common():
        print(f"  {what:55s} {count:6d} ({100 * count / total:.2f} %)")
    if margins:
        a = np.array(margins)
        print(f"  parkings while a target was open: p(intermediate) median {np.median(a[:, 0]):.6f}, "
              f"best p(target) median {np.median(a[:, 1]):.6f}; best p(target) < 0.5 in "
              f"{100 * (a[:, 1] < 0.5).mean():.1f} %")  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1:])
