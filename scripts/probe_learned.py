"""What a trained `model=learned` found: probes from its pair activations to the world's predicates.

    .venv/bin/python scripts/probe_learned.py RUN DATASET [GRAPHS]

For the pairs the network passed messages over in GRAPHS states of DATASET (default 1000),
fit a linear probe (logistic regression on standardised activations) and a depth-3 decision
tree from each round's pair activations e_ij and messages m_ij (pantry/model/learned.py) to
each predicate of the world, computed by the world's own functions (pantry/world/geometry.py)
on the dataset's float64 geometry:

- overlap: j's goal box shares volume with i's box now (i stands in j's goal; j is then
  never at its goal, so this is the expert's "stands in an open object's goal");
- hems_in: j's box now blocks a side of i's box for the gripper (side_cover);
- hems_in_at_goal: j's goal box would block a side of i's box (the "surrounds" rule);
- rests_on: i rests on j now; carries: j rests on i now.

Fitted on the pairs of the first half of the states, scored on the second half (no state on
both sides). The same probes on the 24 raw corner offsets the network is given are the
control: what a probe finds without the network. Prints a Markdown table of balanced
accuracy (the mean of the recall of both classes) per predicate.
"""

from __future__ import annotations

import sys

import numpy as np
import torch
from sklearn.linear_model import LogisticRegression
from sklearn.metrics import balanced_accuracy_score
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.tree import DecisionTreeClassifier

from pantry.config import ModelConfig
from pantry.dataset.tensors import load_dataset
from pantry.evaluate.errors import exact_geometry
from pantry.train.checkpoint import load_checkpoint, model_from_checkpoint
from pantry.world.geometry import box_corners, intersects, side_cover

TOL = 1e-9  # pantry.world.geometry's contact tolerance


def predicates(pos: np.ndarray, goal: np.ndarray, size: np.ndarray, i: np.ndarray, j: np.ndarray,
               clearance: float) -> dict[str, np.ndarray]:  # fmt: skip
    """Each predicate (E,) bool for the pairs (i, j), by the world's functions."""
    lo, hi = box_corners(pos, size)
    glo, ghi = box_corners(goal, size)
    cover = side_cover(lo[i, None], hi[i, None], lo[j, None], hi[j, None], clearance)  # (E, 1, 1, 4)
    goal_cover = side_cover(lo[i, None], hi[i, None], glo[j, None], ghi[j, None], clearance)

    def on(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # a rests on b: geometry.rests_on per pair
        centre = (lo[a, :2] + hi[a, :2]) / 2
        level = np.abs(lo[a, 2] - hi[b, 2]) <= TOL
        inside = np.all((centre >= lo[b, :2] - TOL) & (centre <= hi[b, :2] + TOL), axis=-1)
        return level & inside

    return {
        "overlap": intersects(glo[j], ghi[j], lo[i], hi[i]),
        "hems_in": cover.reshape(len(i), 4).any(axis=1),
        "hems_in_at_goal": goal_cover.reshape(len(i), 4).any(axis=1),
        "rests_on": on(i, j),
        "carries": on(j, i),
    }


def probes(features: np.ndarray, target: np.ndarray, train: np.ndarray) -> tuple[float, float]:
    """Balanced accuracy on the held-out pairs of a linear probe and of a depth-3 tree."""
    test = ~train
    if target[train].all() or not target[train].any():
        return float("nan"), float("nan")
    linear = make_pipeline(StandardScaler(), LogisticRegression(max_iter=2000, class_weight="balanced"))
    linear.fit(features[train], target[train])
    tree = DecisionTreeClassifier(max_depth=3, class_weight="balanced", random_state=0)
    tree.fit(features[train], target[train])
    return (
        balanced_accuracy_score(target[test], linear.predict(features[test])),
        balanced_accuracy_score(target[test], tree.predict(features[test])),
    )


def main(run: str, dataset: str, graphs: int = 1000) -> None:
    payload = load_checkpoint(run)
    cfg = ModelConfig(**payload["config"]["model"])
    if cfg.name != "learned":
        raise SystemExit(f"{run} is a {cfg.name} run; the probe reads model=learned's pair activations")
    model = model_from_checkpoint(payload).eval()
    data = load_dataset(dataset)
    data = data.subset(torch.arange(min(graphs, data.n_graphs)))
    pos, goal, size = exact_geometry(dataset)
    nodes = int(data.n_objects.sum())
    pos, goal, size = pos[:nodes], goal[:nodes], size[:nodes]
    with torch.no_grad():
        _, pairs = model.run(data.features(True, True), data.batch, data.n_graphs, keep=True)
    i, j = pairs.receiver.numpy(), pairs.sender.numpy()
    clearance = float(data.world[0, -1])
    truth = predicates(pos, goal, size, i, j, clearance)
    train = data.batch.numpy()[i] < data.n_graphs // 2
    sources = {"raw offsets r_ij (24)": pairs.inputs.numpy()}
    for k, (e, m) in enumerate(zip(pairs.hidden, pairs.messages, strict=True)):
        sources[f"round {k + 1}: e_ij ({e.shape[1]})"] = e.numpy()
        sources[f"round {k + 1}: m_ij ({m.shape[1]})"] = m.numpy()
    every = torch.cat(pairs.hidden + pairs.messages, dim=1)
    sources[f"every round's e_ij and m_ij ({every.shape[1]})"] = every.numpy()
    print(
        f"{len(i)} pairs of {data.n_graphs} states of {dataset} ({int(train.sum())} to fit, the rest to score)"
    )
    print("balanced accuracy on held-out pairs, linear probe / depth-3 tree\n")
    names = list(truth)
    print("| probed from | " + " | ".join(f"{n} ({truth[n].mean():.1%} of pairs)" for n in names) + " |")
    print("|---|" + "---|" * len(names))
    for source, features in sources.items():
        cells = []
        for name in names:
            linear, tree = probes(features, truth[name], train)
            cells.append(f"{100 * linear:.2f} / {100 * tree:.2f}")
        print(f"| {source} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    if len(sys.argv) not in (3, 4):
        raise SystemExit(__doc__.strip().splitlines()[2].strip())
    main(sys.argv[1], sys.argv[2], *(int(a) for a in sys.argv[3:]))
