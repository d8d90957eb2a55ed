"""The rule-based reference: a depth-limited decision tree over geometric's inputs.

`model=geometric` is handed the world's own predicates (overlap, hems in, rests on, carries;
pantry.model.geometric.pair_relations). How much of its accuracy is learning and how much is
given shows in what a small CART tree (scikit-learn) makes of the same inputs, with no
message passing: per object its 11 node features, and over its near neighbours (the pairs
geometric lets send messages) the max and the sum of each of the 40 pair relations and the
neighbour count. Fitted on the training split of a run's data, scored on the same fresh
states as the networks.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from pantry import keys
from pantry.dataset.tensors import GraphDataset
from pantry.model.dense import dense_layout, flat_output
from pantry.model.geometric import PAIR_FEATURES, node_features, pair_relations

TREE_DEPTH = 8  # the probe: 15 leaves at depth 8 matched geometric; deeper only memorises
PAIRS_PER_PASS = 500_000  # (graph, i, j) pairs per pass: (pairs, 40) float32 relations, ~80 MB
FEATURES = 11 + 2 * PAIR_FEATURES + 1  # node, max and sum over near neighbours, their count


def tree_features(data: GraphDataset, clearance: float) -> np.ndarray:
    """(N, FEATURES) float32 per node of `data`, in its node order (see the module's docstring)."""
    n = int(data.n_objects.max())
    per_pass = max(1, PAIRS_PER_PASS // (n * n))
    parts = []
    for start in range(0, data.n_graphs, per_pass):
        part = data.subset(torch.arange(start, min(start + per_pass, data.n_graphs)))
        parts.append(_features(part, clearance))
    return np.concatenate(parts)


def _features(data: GraphDataset, clearance: float) -> np.ndarray:
    x = data.features(include_sizes=True)  # (N, 9)
    dense, valid, rank = dense_layout(x, data.batch, data.n_graphs)  # (G, n, 9)
    pos, goal, size = dense[..., 0:3], dense[..., 3:6], dense[..., 6:9]
    n = dense.shape[1]
    relations, close = pair_relations(pos, goal, size, clearance)  # (G, n, n, 40), (G, n, n)
    near = close & ~torch.eye(n, dtype=torch.bool)  # (G, n, n): j sends to i in geometric
    if valid is not None:  # padding of mixed sizes is nobody's neighbour
        near = near & valid.unsqueeze(2) & valid.unsqueeze(1)
    mask = near.unsqueeze(-1)
    # overlaps lie in [-1, 2] and flags in {0, 1}: -2 marks "no near neighbour" for the max
    largest = relations.masked_fill(~mask, -2.0).amax(dim=2)  # (G, n, 40)
    total = relations.masked_fill(~mask, 0.0).sum(dim=2)  # (G, n, 40)
    count = near.sum(dim=2, keepdim=True).to(relations.dtype)  # (G, n, 1)
    per_node = torch.cat([node_features(pos, goal, size), largest, total, count], dim=-1)
    return flat_output(per_node, data.batch, rank).numpy()  # (N, FEATURES)


def fit_tree(data: GraphDataset, clearance: float, seed: int = 0, depth: int = TREE_DEPTH) -> dict:
    """The tree fitted on every node of `data`: {"tree", "leaves", "depth", "nodes", "seconds"}."""
    from sklearn.tree import DecisionTreeClassifier  # the report and the protocol run without it

    start = time.perf_counter()
    features = tree_features(data, clearance)
    tree = DecisionTreeClassifier(max_depth=depth, random_state=seed).fit(features, data.y.numpy())
    return {
        "tree": tree,
        "leaves": int(tree.get_n_leaves()),
        "depth": int(tree.get_depth()),
        "nodes": len(features),
        "seconds": time.perf_counter() - start,
    }


def score_tree(tree: object, data: GraphDataset, clearance: float) -> dict:
    """Per-object accuracy and recall per true class (keys.RECALL, None for an absent class)
    of `tree` on `data`."""
    predicted = tree.predict(tree_features(data, clearance))  # type: ignore[attr-defined]
    truth = data.y.numpy()
    row = {keys.ACCURACY: float((predicted == truth).mean()), "nodes": len(truth)}
    for code, name in enumerate(keys.RECALL):
        of_class = truth == code
        row[name] = float((predicted[of_class] == code).mean()) if of_class.any() else None
    return row
