"""Training data for model=learned from many worlds (pantry.dataset.varied), in one process.

    .venv/bin/python scripts/varied_data.py OUT GRAPHS_PER_COUNT WORLDS_PER_COUNT [BASE_SHARE] [SEED]

For each object count 1..10, GRAPHS_PER_COUNT states of world=table_large's kind split over
WORLDS_PER_COUNT worlds (BASE_SHARE of them table_large itself, the rest drawn by
`varied_worlds`), as OUT/n{N}_w{I}; existing datasets of the same config are reused. Prints
the `data=[...]` argument for `pantry train` and each drawn world.
"""

from __future__ import annotations

import json
import sys
import time

from pantry.cli.app import compose_config, to_schema
from pantry.dataset import ensure_dataset
from pantry.dataset.varied import varied_datasets


def main(argv: list[str]) -> None:
    out, graphs, per_count = argv[0], int(argv[1]), int(argv[2])
    base_share = int(argv[3]) if len(argv) > 3 else 0
    seed = int(argv[4]) if len(argv) > 4 else 0
    cfg = to_schema(compose_config("generate", ["world=table_large"]))
    configs = varied_datasets(
        cfg.world, cfg.expert, list(range(1, 11)), graphs, per_count, seed, out, base_share
    )
    clock = time.process_time()
    for gen in configs:
        ensure_dataset(gen)
        w = gen.world
        print(
            json.dumps({"out": gen.out, "n": gen.n_objects, "graphs": gen.n_graphs, "clearance": w.gripper_clearance,
                        "min_gap": w.min_gap, "width": w.width, "depth": w.depth, "max_levels": w.max_levels,
                        "p_stack": w.p_stack}),
            flush=True,
        )  # fmt: skip
    print(f"generated in {time.process_time() - clock:.1f} s CPU")
    print("data=[" + ",".join(g.out for g in configs) + "]")


if __name__ == "__main__":
    main(sys.argv[1:])
