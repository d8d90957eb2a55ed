"""Each object's deciding rule names the label the generator gave it."""

from __future__ import annotations

from pantry import keys
from pantry.dataset import write_dataset
from pantry.dataset.tensors import load_dataset
from pantry.evaluate.errors import exact_geometry, node_rules
from pantry.world.scene import Table
from tests.conftest import generate_config


def test_every_rule_names_the_stored_label(tmp_path) -> None:
    cfg = generate_config("n_objects=6", "n_graphs=200", "seed=4")
    write_dataset(tmp_path / "n6", cfg)
    data = load_dataset(tmp_path / "n6")
    w = cfg.world
    table = Table(w.width, w.depth, w.staging_depth, w.gripper_clearance)
    ptr = data.ptr.tolist()
    pos, goal, sizes = exact_geometry(tmp_path / "n6")
    seen = set()
    for g in range(data.n_graphs):
        a, b = ptr[g], ptr[g + 1]
        rules = node_rules(pos[a:b], goal[a:b], sizes[a:b], table)
        for rule, label in zip(rules, data.y[a:b].tolist(), strict=True):
            assert rule.split(":")[0] == keys.LABEL_NAMES[label], rule
            seen.add(rule)
    assert len(seen) >= 5  # most rules occur in 200 six-object states
