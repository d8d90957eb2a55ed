"""Worlds no model was trained on (profile=beyond): the jobs that score and roll out each
trained model, unchanged, in world variants, and the measure of how much each variant changes
the expert's labels.

For each variant (ReproduceConfig.world_variants) and for the training world itself:
`world_graphs` fresh states of `world_objects` objects generated in it, every model's first
seed scored on them (`pantry evaluate`), and rolled out there (`pantry rollout
world_from_run=false`), the expert solving each scene once for all models. A model with a world
constant built in (geometric's clearance) is refused where the variant's value differs
(`ModelConfig.check_world`, the rule of every stage): the report says so instead of a number.

How much a variant changes the labels (`labels.json`): the same states labelled by the
expert under both worlds' rules, both ways (the variant's states under the training world's
table and clearance, and the training world's states of the same count and seed under the
variant's). The rules read only the clearance and the work area (a goal outside it is not a
legal move), so a variant of the catalog, the stack height or the gap relabels nothing by
construction: it changes which states occur, and its label histogram beside the training
world's says how. The clearance acts only through "surrounded" (all four sides hemmed in),
which the sampler and the expert never let arise, so it relabels very few objects at any
value (README: measured).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from pantry import keys
from pantry.atomic import write_text
from pantry.config import (
    EvaluateConfig,
    GenerateConfig,
    PolicyConfig,
    ReproduceConfig,
    RolloutConfig,
    WorldConfig,
    variant_world,
)
from pantry.errors import PantryError
from pantry.evaluate.datasets import generator_config

WORLDS_DIR = keys.WORLDS_DIR
TRAINING_WORLD = "training"  # the row of the world the models were trained in, same sizes
LABELS_FILE = keys.WORLD_LABELS


def worlds(cfg: ReproduceConfig) -> dict[str, WorldConfig]:
    """The training world first, then every variant, by name."""
    found = {TRAINING_WORLD: cfg.world}
    for name, overrides in cfg.world_variants.items():
        found[name] = variant_world(cfg.world, dict(overrides), f"world_variants.{name}")
    return found


def world_dataset(cfg: ReproduceConfig, name: str, world: WorldConfig) -> GenerateConfig:
    base = {"world": dataclasses.asdict(world), "expert": dataclasses.asdict(cfg.expert)}
    out = f"{cfg.data_root}/{WORLDS_DIR}/{name}/n{cfg.world_objects}_g{cfg.world_graphs}_s{cfg.world_seed}"
    return generator_config(base, cfg.world_objects, cfg.world_graphs, cfg.world_seed, out, False)


def world_folder(cfg: ReproduceConfig, name: str) -> Path:
    return Path(cfg.out) / WORLDS_DIR / name


def evaluation_config(cfg: ReproduceConfig, name: str, run: str, data: str) -> EvaluateConfig:
    """`pantry evaluate run=RUN data=[DATA]` into OUT/worlds/<name>/<run's folder>/eval."""
    out = world_folder(cfg, name) / Path(run).name / "eval"
    return EvaluateConfig(run=run, data=[data], out=str(out), progress=False)


def rollout_config(cfg: ReproduceConfig, name: str, world: WorldConfig, run: str) -> RolloutConfig:
    """`pantry rollout run=RUN world_from_run=false` in `world`, OUT/worlds/<name>/<run>/rollout_*."""
    out = world_folder(cfg, name) / Path(run).name / f"rollout_{cfg.world_policy}_n{cfg.world_objects}"
    return RolloutConfig(
        run=run,
        policy=PolicyConfig(name=cfg.world_policy),
        n_objects=cfg.world_objects,
        episodes=cfg.world_episodes,
        seed=cfg.world_seed,
        out=str(out),
        progress=False,
        world_from_run=False,
        world=world,
        expert=cfg.expert,
    )


def relabelled(path: str, training: WorldConfig) -> dict:
    """How the labels of dataset `path`'s states change under the expert of `training`'s
    table and clearance: the share of objects whose label differs, and both label histograms
    (share per class, keys.LABEL_NAMES order)."""
    from pantry.dataset import read_tables
    from pantry.expert.labels import label_state
    from pantry.world.scene import Scene, Table

    nodes, graphs, _ = read_tables(path)
    sizes = np.stack([nodes.column(c).to_numpy() for c in keys.SIZE], axis=1)
    pos = np.stack([nodes.column(c).to_numpy() for c in keys.POS], axis=1)
    goal = np.stack([nodes.column(c).to_numpy() for c in keys.GOAL], axis=1)
    own = nodes.column(keys.LABEL).to_numpy().astype(np.int64)
    counts = graphs.column(keys.N_OBJECTS).to_numpy().astype(np.int64)
    again = np.empty_like(own)
    start = 0
    for n in counts:
        w = training.sized_for(int(n))
        table = Table(w.width, w.depth, w.staging_depth, w.gripper_clearance)
        part = slice(start, start + int(n))
        scene = Scene(["box"] * int(n), sizes[part], pos[part], goal[part], table)
        again[part] = label_state(scene)
        start += int(n)
    classes = range(len(keys.LABEL_NAMES))
    return {
        "objects": len(own),
        "relabelled_share": float((again != own).mean()),
        "label_share": [float((own == c).mean()) for c in classes],
        "training_label_share": [float((again == c).mean()) for c in classes],
    }


def write_labels(cfg: ReproduceConfig, name: str, path: str, training_path: str) -> dict:
    """OUT/worlds/<name>/labels.json: `relabelled` both ways, the variant's states (dataset
    `path`) under the training world's rules and the training world's states of the same count
    and seed (`training_path`) under the variant's, and their fingerprints."""
    from pantry.dataset import fingerprint

    world = worlds(cfg)[name]
    result = {
        "changes": dict(cfg.world_variants[name]),
        "world": dataclasses.asdict(world),
        "variant_states": relabelled(path, cfg.world),
        "training_states": relabelled(training_path, world),
        "fingerprints": [fingerprint(path), fingerprint(training_path)],
    }
    write_text(world_folder(cfg, name) / LABELS_FILE, json.dumps(result, indent=2) + "\n")
    return result


def labels_done(cfg: ReproduceConfig, name: str, path: str, training_path: str) -> dict | None:
    """labels.json of `name` when it describes the two datasets as they are now, else None."""
    from pantry.dataset import fingerprint

    try:
        done = json.loads((world_folder(cfg, name) / LABELS_FILE).read_text())
        same = done.get("fingerprints") == [fingerprint(path), fingerprint(training_path)]
        return done if same else None
    except (OSError, ValueError, PantryError):
        return None
