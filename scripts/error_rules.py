"""Which rule of the expert's a trained planner gets wrong, per object count.

    .venv/bin/python scripts/error_rules.py RUN DATASET [DATASET ...]

For each fresh dataset (e.g. runs/beyond/../datasets/beyond/eval/n15_*), prints a Markdown
table: the rule that decided each object's true label (pantry.evaluate.errors), how many
objects it decided, how many of them the run's model labelled wrongly, the error rate,
the rule's share of all errors, and what the model said instead; then the first few
wrong states (graph, object, true and predicted label, rule).
"""

from __future__ import annotations

import sys

from pantry.config import WorldConfig
from pantry.dataset import read_info
from pantry.evaluate.errors import error_rules, rule_lines


def main(run: str, datasets: list[str]) -> None:
    for path in datasets:
        info = read_info(path)
        world = WorldConfig(**info["config"]["world"])
        examples: list[dict] = []
        counts = error_rules(run, path, world, examples=examples, keep=5)
        print(f"\n{path} ({info['config']['n_objects']} objects)\n")
        print("\n".join(rule_lines(counts)))
        for e in examples:
            print(f"  graph {e['graph']}, object {e['node']}: {e['true']} as {e['predicted']} ({e['rule']})")


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2:])
