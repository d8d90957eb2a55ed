"""Where a trained planner goes wrong: each wrong label traced to the rule of the expert's
(DESIGN.md section 3, pantry/expert/labels.py) that decided the true label.

`error_rules(run, dataset)` re-derives the expert's facts for every state of a fresh
dataset (open, free, blocks (a)/(b)/(c), goal move legal, surrounds, carrier settled),
names the rule behind each object's label, and counts the model's mistakes per rule and
predicted label; `rule_shares` turns that into each rule's error rate, so a rule that is
rare but often missed stands out beside one that is common and seldom missed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pantry import keys
from pantry.config import WorldConfig
from pantry.dataset.tensors import load_dataset
from pantry.evaluate.zero_shot import predict_in_chunks
from pantry.expert.labels import analyse_arrays
from pantry.train.checkpoint import load_checkpoint, model_from_checkpoint
from pantry.world.geometry import box_corners
from pantry.world.scene import Table
from pantry.world.transition import goal_moves_legal_arrays, pairwise_hits


def node_rules(pos: np.ndarray, goal: np.ndarray, sizes: np.ndarray, table: Table) -> list[str]:
    """(n,) the rule that decides each object's expert label in one state."""
    lo, hi = box_corners(pos, sizes)
    goal_lo, goal_hi = box_corners(goal, sizes)
    a = analyse_arrays(pos, goal, lo, hi, goal_lo, goal_hi, table)
    goal_hits = pairwise_hits(goal_lo, goal_hi, lo, hi)
    legal, _, _ = goal_moves_legal_arrays(lo, hi, goal, goal_lo, goal_hi, table, a.free, goal_hits)
    blocks_a = (goal_hits & a.open[:, None]).any(axis=0)
    blocks_b = a.open & a.surrounds.any(axis=0)
    rules = []
    for i, label in enumerate(a.labels):
        if label == keys.TARGET:
            rules.append("target: open, free, goal move legal")
        elif label == keys.INTERMEDIATE:
            why = (
                "(a) on another's goal"
                if blocks_a[i]
                else "(b) would be walled in"
                if blocks_b[i]
                else "(c) on a carrier that moves"
            )
            rules.append(f"intermediate: blocks {why}")
        elif not a.open[i]:
            rules.append("leave: at its goal")
        elif not a.free[i]:
            rules.append("leave: not free (carries or hemmed in)")
        elif not legal[i] and goal_hits[i].any():
            rules.append("leave: another object stands in its goal")
        elif not legal[i]:
            rules.append("leave: its goal's carrier is not there (raised goal)")
        elif a.surrounds[i].any():
            rules.append("leave: its goal would wall another in")
        else:
            rules.append("leave: goal carrier not settled")
    return rules


def exact_geometry(dataset: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, 3) float64 positions, goals and sizes as the dataset stores them, in node order: the
    model's float32 tensors are too coarse to re-derive the expert's contact tests."""
    from pantry.dataset.reader import read_tables

    nodes, _, _ = read_tables(dataset)
    return tuple(np.stack([nodes.column(c).to_numpy() for c in cols], axis=1).astype(np.float64)
                 for cols in (keys.POS, keys.GOAL, keys.SIZE))  # fmt: skip


def error_rules(
    run: str | Path, dataset: str | Path, world: WorldConfig, examples: list | None = None, keep: int = 0
) -> dict[str, dict[str, int]]:
    """rule -> {"nodes": objects it decided, "wrong": of them the model got wrong,
    "as_<label>": wrong ones by the model's label}, over every state of `dataset`; the
    first `keep` wrong objects are appended to `examples` (graph, node, true, predicted, rule)."""
    from pantry.config import ModelConfig

    payload = load_checkpoint(run)
    model = model_from_checkpoint(payload).eval()
    model_cfg = ModelConfig(**payload["config"]["model"])
    data = load_dataset(dataset)
    pred = predict_in_chunks(model, data, model_cfg.include_sizes, model_cfg.include_world).argmax(1).numpy()
    y = data.y.numpy()
    pos, goal, sizes = exact_geometry(dataset)
    ptr = data.ptr.tolist()
    counts: dict[str, dict[str, int]] = {}
    for g in range(data.n_graphs):
        a, b = ptr[g], ptr[g + 1]
        n = b - a
        w = world.sized_for(n)
        table = Table(w.width, w.depth, w.staging_depth, w.gripper_clearance)
        rules = node_rules(pos[a:b], goal[a:b], sizes[a:b], table)
        for node, (rule, truth, guess) in enumerate(zip(rules, y[a:b], pred[a:b], strict=True)):
            entry = counts.setdefault(rule, {"nodes": 0, "wrong": 0})
            entry["nodes"] += 1
            if truth != guess:
                entry["wrong"] += 1
                key = f"as_{keys.LABEL_NAMES[int(guess)]}"
                entry[key] = entry.get(key, 0) + 1
                if examples is not None and len(examples) < keep:
                    examples.append(
                        {
                            "graph": g,
                            "node": node,
                            "true": keys.LABEL_NAMES[int(truth)],
                            "predicted": keys.LABEL_NAMES[int(guess)],
                            "rule": rule,
                        }
                    )
    return counts


def rule_lines(counts: dict[str, dict[str, int]]) -> list[str]:
    """A plain-text table: rule, objects, wrong, error rate, share of all errors, as what."""
    total = sum(c["wrong"] for c in counts.values()) or 1
    lines = []
    for rule, c in sorted(counts.items(), key=lambda kv: -kv[1]["wrong"]):
        as_ = ", ".join(f"{k[3:]} {v}" for k, v in sorted(c.items()) if k.startswith("as_"))
        rate = c["wrong"] / c["nodes"] if c["nodes"] else 0.0
        lines.append(
            f"| {rule} | {c['nodes']} | {c['wrong']} | {100 * rate:.2f} % | {100 * c['wrong'] / total:.0f} % | {as_ or '–'} |"
        )
    return [
        "| rule deciding the true label | objects | wrong | error rate | share of errors | predicted |",
        "|---|---|---|---|---|---|",
        *lines,
    ]
