"""How much a world variant changes the expert's labels: the same states labelled under both
worlds' rules, both ways (pantry.reproduce.worlds.relabelled), for candidate variants.

    .venv/bin/python scripts/world_label_change.py OUT [N_OBJECTS] [N_GRAPHS] [VARIANT=JSON ...]

Without variants it tries the clearances 0.01-0.2 m and the tables, catalogs, stack heights
and gaps profile=beyond chooses from. Datasets are generated under OUT (profile=beyond's world,
seed 4000, as its unseen-worlds stage does) and reused on a second run.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time

from pantry.cli.app import compose_config, to_schema
from pantry.config import variant_world
from pantry.dataset import ensure_dataset
from pantry.evaluate.datasets import generator_config
from pantry.reproduce.worlds import relabelled

CANDIDATES = {
    **{f"clearance_{c}": {"gripper_clearance": c} for c in (0.01, 0.015, 0.05, 0.06, 0.1, 0.2)},
    "table_0.6x0.45": {"width": 0.6, "depth": 0.45},
    "table_1.2x0.9": {"width": 1.2, "depth": 0.9},
    "levels_5": {"max_levels": 5, "p_stack": 0.6},
    "cubes": {"catalog": "cubes"},
    "ycb_x1.3": {"size_scale": 1.3},
    "min_gap_0": {"min_gap": 0.0},
}


def main(argv: list[str]) -> None:
    out = argv[0]
    n = int(argv[1]) if len(argv) > 1 else 10
    graphs = int(argv[2]) if len(argv) > 2 else 200
    given = dict(arg.split("=", 1) for arg in argv[3:])
    variants = {k: json.loads(v) for k, v in given.items()} or CANDIDATES
    cfg = to_schema(compose_config("reproduce", ["profile=beyond"]))

    def dataset(name: str, world) -> str:
        base = {"world": dataclasses.asdict(world), "expert": dataclasses.asdict(cfg.expert)}
        gen = generator_config(base, n, graphs, 4000, f"{out}/{name}", False)
        ensure_dataset(gen)
        return gen.out

    training = dataset("training", cfg.world)
    print(f"{n} objects, {graphs} states per world; relabelled share of objects, labels T / L / I (%)")
    print(
        "| variant | variant's states under the training rules | training states under the variant's | labels |"
    )
    print("|---|---|---|---|")
    for name, changes in variants.items():
        start = time.perf_counter()
        world = variant_world(cfg.world, changes, name)
        ours, theirs = relabelled(dataset(name, world), cfg.world), relabelled(training, world)
        shares = " / ".join(f"{100 * v:.1f}" for v in ours["label_share"])
        print(
            f"| {name} | {100 * ours['relabelled_share']:.2f} % | {100 * theirs['relabelled_share']:.2f} % "
            f"| {shares} | ({time.perf_counter() - start:.1f} s)",
            flush=True,
        )


if __name__ == "__main__":
    main(sys.argv[1:])
