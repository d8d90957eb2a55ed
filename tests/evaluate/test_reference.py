"""The rule-based reference: the tree's features by hand, their independence of batching, and
what a depth-8 tree makes of them on the expert's states."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from sklearn.metrics import recall_score

from pantry.dataset import write_dataset
from pantry.dataset.tensors import GraphDataset, load_dataset
from pantry.evaluate import reference
from pantry.evaluate.reference import FEATURES, fit_tree, score_tree, tree_features
from pantry.model.geometric import RELATIONS
from tests.conftest import generate_config

CLEARANCE = 0.03
CUBE = [0.1, 0.1, 0.1]
ROWS = [  # pos, goal, size (tests/model/test_geometric.py's hand-built scene)
    ([0.2, 0.2, 0.0], [0.2, 0.2, 0.0], CUBE),  # A, at its goal
    ([0.2, 0.2, 0.1], [0.5, 0.2, 0.0], [0.05, 0.05, 0.05]),  # B, on A
    ([0.5, 0.2, 0.0], [0.2, 0.2, 0.0], CUBE),  # C
    ([0.32, 0.2, 0.0], [0.32, 0.2, 0.0], CUBE),  # D, 2 cm beyond A's +x face
    ([0.7, 0.5, 0.0], [0.7, 0.5, 0.0], [0.05, 0.05, 0.05]),  # E, far from all
]


def graphs(*scenes: list) -> GraphDataset:
    rows = [r for scene in scenes for r in scene]
    t = torch.tensor([p + g + s for p, g, s in rows], dtype=torch.float32)
    counts = torch.tensor([len(s) for s in scenes])
    return GraphDataset(
        t[:, 0:3], t[:, 3:6], t[:, 6:9], torch.zeros(len(rows), dtype=torch.int64),
        torch.repeat_interleave(torch.arange(len(scenes)), counts), counts, torch.arange(len(scenes)),
    )  # fmt: skip


def column(kind: str, name: str, receiver_box: int = 0, sender_box: int = 0) -> int:
    """Index into the FEATURES columns: kind 'max' or 'sum' of relation `name` for a box pair."""
    offset = 11 + (0 if kind == "max" else 40)
    return offset + (receiver_box * 2 + sender_box) * len(RELATIONS) + RELATIONS.index(name)


def test_features_of_a_hand_built_scene() -> None:
    f = tree_features(graphs(ROWS), CLEARANCE)
    assert f.shape == (5, FEATURES)
    a, b, c, d, e = range(5)
    # open: only B and C are away from their goals
    assert f[:, 0].tolist() == [0, 1, 1, 0, 0]
    # B rests on A (now, now): the max and the sum over B's near neighbours are 1; A carries B
    assert f[b, column("max", "rests_on")] == 1 and f[b, column("sum", "rests_on")] == 1
    assert f[a, column("max", "carries")] == 1 and f[a, column("max", "rests_on")] == 0
    # D hems in A's +x side; C's goal box hits A's box (receiver now, sender at goal)
    assert f[a, column("max", "+x")] == 1 and f[a, column("max", "hits", 0, 1)] == 1
    # E is near no one: count 0, every max at the "none" mark -2, every sum 0
    assert f[e, -1] == 0
    assert np.all(f[e, 11:51] == -2) and np.all(f[e, 51:91] == 0)
    assert f[a, -1] == 3  # B, C (its goal box), D
    assert f[a, column("sum", "rests_on")] == 0 and f[d, column("sum", "+x")] == 0


def test_features_do_not_depend_on_batching_or_chunks(monkeypatch) -> None:
    """Scenes of mixed sizes padded together, or one pass per graph: the same features."""
    alone = [tree_features(graphs(scene), CLEARANCE) for scene in (ROWS, ROWS[:3], ROWS[1:])]
    together = tree_features(graphs(ROWS, ROWS[:3], ROWS[1:]), CLEARANCE)
    np.testing.assert_array_equal(together, np.concatenate(alone))
    monkeypatch.setattr(reference, "PAIRS_PER_PASS", 1)  # one graph per pass
    np.testing.assert_array_equal(tree_features(graphs(ROWS, ROWS[:3], ROWS[1:]), CLEARANCE), together)


@pytest.fixture(scope="module")
def states(tmp_path_factory) -> dict[str, GraphDataset]:
    root = tmp_path_factory.mktemp("tree")
    found = {}
    for name, seed, g in (("train", 0, 300), ("fresh", 1000, 100)):
        write_dataset(root / name, generate_config("n_objects=6", f"n_graphs={g}", f"seed={seed}"))
        found[name] = load_dataset(root / name)
    return found


def test_a_small_tree_recovers_the_experts_labels(states) -> None:
    """On the world's predicates a depth-8 tree nearly reproduces the expert: the issue's finding
    (100 % at n = 5 from 1k states); from 300 states here, at least 97 % on fresh ones."""
    fitted = fit_tree(states["train"], CLEARANCE)
    assert fitted["depth"] <= 8 and fitted["nodes"] == 300 * 6
    scored = score_tree(fitted["tree"], states["fresh"], CLEARANCE)
    assert scored["accuracy"] >= 0.97
    predicted = fitted["tree"].predict(tree_features(states["fresh"], CLEARANCE))
    truth = states["fresh"].y.numpy()
    recalls = recall_score(truth, predicted, labels=[0, 1, 2], average=None, zero_division=np.nan)
    for name, value in zip(("recall_target", "recall_leave", "recall_intermediate"), recalls):
        assert scored[name] == pytest.approx(value)
    assert scored["accuracy"] == pytest.approx(float((predicted == truth).mean()))
