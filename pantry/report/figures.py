"""The report's figures as PNG bytes: the paper's figures 5 and 6, confusion matrices, rollout success.

Each function takes the report's table rows and returns None when its data is
absent, so the caller can say so in REPORT.md. Figures are drawn on a bare
`Figure` with the Agg canvas: no pyplot state, no display needed.
"""

from __future__ import annotations

import io

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pantry import keys
from pantry.report import paper
from pantry.report.collect import base_name, ordered_models
from pantry.report.tables import CONFUSION_COLUMNS, model_label, plural, summary_stats

FIGSIZE = (6.4, 4.0)  # inches; at DPI this is 768 x 480 pixels, readable inline in REPORT.md
WIDE_FIGSIZE = (9.6, 3.6)  # the confusion matrices, side by side
CONFUSION_PANELS = 3  # at least this many panels, so a matrix has the same size in every report
DPI = 120
COLOURS = {"gnn": "tab:blue", "mlp": "tab:orange", "baseline": "tab:gray"}
FALLBACK_COLOURS = ("tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive")


def colour(name: str, index: int) -> str:
    return COLOURS.get(name, FALLBACK_COLOURS[index % len(FALLBACK_COLOURS)])


def _png(fig: Figure) -> bytes:
    FigureCanvasAgg(fig)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=DPI, metadata={"Software": None})  # no version: reproducible bytes
    return buffer.getvalue()


def _band(ax, groups: dict[int, list[float]], label: str, colour: str, marker: str | None) -> None:
    """Mean line over min..max shading (the paper's presentation of its seeds), x ascending."""
    xs = sorted(groups)
    stats = [summary_stats(groups[x]) for x in xs]
    keep = [(x, s) for x, s in zip(xs, stats) if s is not None]
    if not keep:
        return
    x = np.array([k[0] for k in keep])
    lo, mean, hi = (np.array([k[1][i] for k in keep]) * 100 for i in range(3))
    ax.fill_between(x, lo, hi, color=colour, alpha=0.25, linewidth=0)
    ax.plot(x, mean, color=colour, marker=marker, label=label)


def fig6_test_accuracy(curves: list[dict]) -> bytes | None:
    """Test accuracy per epoch, min/mean/max over seeds, one curve per model (the paper's figure 6)."""
    if not curves:
        return None
    fig = Figure(figsize=FIGSIZE)
    ax = fig.add_subplot()
    for i, name in enumerate(ordered_models(r["model"] for r in curves)):
        rows = [r for r in curves if r["model"] == name]
        groups: dict[int, list[float]] = {}
        for r in rows:
            groups.setdefault(r["epoch"], []).append(r["accuracy"])
        seeds = len({r["run"] for r in rows})
        _band(ax, groups, f"{model_label(name)} ({plural(seeds, 'seed')})", colour(name, i), None)
        claim = paper.TEST_ACCURACY.get(base_name(name))
        if claim is not None:  # the paper's level, for comparison
            ax.axhline(100 * claim.value, color=colour(name, i), linestyle=":", linewidth=1)
    ax.set_xlabel("epoch")
    ax.set_ylabel("test accuracy (%)")
    ax.set_ylim(0, 100)
    ax.set_title("Test accuracy, min/mean/max over seeds (paper fig. 6; dotted: paper)")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    return _png(fig)


def fig5_zero_shot(results: list[dict]) -> bytes | None:
    """Zero-shot accuracy per object count, min/mean/max over seeds, per model (the paper's figure 5)."""
    rows = [r for r in results if r["source"] == "eval" and r["applicable"] and r["accuracy"] is not None]
    if not rows:
        return None
    fig = Figure(figsize=FIGSIZE)
    ax = fig.add_subplot()
    for i, name in enumerate(ordered_models(r["model"] for r in rows)):
        mine = [r for r in rows if r["model"] == name]
        groups: dict[int, list[float]] = {}
        for r in mine:
            groups.setdefault(r["n_objects"], []).append(r["accuracy"])
        seeds = len({r["run"] for r in mine})
        _band(ax, groups, f"{model_label(name)} ({plural(seeds, 'seed')})", colour(name, i), "o")
    span = paper.ZERO_SHOT_RANGE
    level = 100 * paper.ZERO_SHOT_CLAIM.value
    ax.hlines(level, span[0], span[-1], colors="black", linestyles=":", linewidth=1)
    ax.annotate(f"paper: GNN {paper.ZERO_SHOT_CLAIM.text}", (span[0], level + 2))
    trained = sorted({r["train_n_objects"] for r in rows if r["train_n_objects"] is not None})
    for n in trained:
        ax.axvline(n, color="black", alpha=0.3, linewidth=1)
    ax.set_xlabel("objects per scene" + (f" (trained on {', '.join(map(str, trained))})" if trained else ""))
    ax.set_ylabel("accuracy (%)")
    ax.set_ylim(0, 100)
    ax.set_xticks(sorted({r["n_objects"] for r in rows} | set(span)))
    ax.set_title("Zero-shot accuracy per object count (paper fig. 5)")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    return _png(fig)


def confusion_matrices(results: list[dict]) -> dict[str, np.ndarray]:
    """Per model: (C, C) counts summed over seeds, row = true, column = predicted.

    Taken from each run's evaluation at its own training object count; models
    without one are left out (the test split's confusion is not on disk).
    """
    matrices: dict[str, np.ndarray] = {}
    for r in results:
        if r["source"] != "eval" or not r["applicable"] or r["n_objects"] != r["train_n_objects"]:
            continue
        if any(r[c] is None for c in CONFUSION_COLUMNS):
            continue
        counts = np.array([r[c] for c in CONFUSION_COLUMNS], dtype=np.int64).reshape(keys.N_CLASSES, -1)
        matrices[r["model"]] = matrices.get(r["model"], 0) + counts
    return {name: matrices[name] for name in ordered_models(matrices)}


def row_normalised(counts: np.ndarray) -> np.ndarray:
    """Each true class's row as fractions of its support (NaN for a class with none)."""
    support = counts.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(support > 0, counts / np.maximum(support, 1), np.nan)


def confusion_figure(results: list[dict]) -> bytes | None:
    """Row-normalised confusion matrix per model, summed over seeds at the training object count."""
    matrices = confusion_matrices(results)
    if not matrices:
        return None
    fig = Figure(figsize=WIDE_FIGSIZE)
    axes = fig.subplots(1, max(CONFUSION_PANELS, len(matrices)), squeeze=False)[0]
    for ax in axes[len(matrices) :]:
        ax.set_axis_off()
    names = list(keys.LABEL_NAMES)
    for ax, (name, counts) in zip(axes, matrices.items()):
        share = row_normalised(counts)
        ax.imshow(np.nan_to_num(share), vmin=0, vmax=1, cmap="Blues")
        for t in range(len(names)):
            for p in range(len(names)):
                value = share[t, p]
                text = "–" if np.isnan(value) else f"{100 * value:.0f}%"
                ax.text(p, t, text, ha="center", va="center", color="white" if value > 0.6 else "black")
        ax.set_xticks(range(len(names)), names, rotation=30)
        ax.set_yticks(range(len(names)), names)
        ax.set_xlabel("predicted")
        ax.set_ylabel("true")
        ax.set_title(f"{model_label(name)} ({int(counts.sum())} nodes)")
    fig.suptitle("Confusion, row-normalised, summed over seeds, at the training object count")
    fig.tight_layout()
    return _png(fig)


def rollout_success(rollouts: list[dict]) -> bytes | None:
    """Closed-loop success rate per object count, min/mean/max over runs, per model and policy."""
    if not rollouts:
        return None
    fig = Figure(figsize=FIGSIZE)
    ax = fig.add_subplot()
    keys_seen = sorted({(r["model"] or "", r["policy"]) for r in rollouts})
    for i, (model, policy) in enumerate(keys_seen):
        mine = [r for r in rollouts if (r["model"] or "", r["policy"]) == (model, policy)]
        groups: dict[int, list[float]] = {}
        for r in mine:
            groups.setdefault(r["n_objects"], []).append(r["success_rate"])
        label = f"{model_label(model)} / {policy}" if model else policy
        _band(
            ax, groups, label, colour(model, i) if model else FALLBACK_COLOURS[i % len(FALLBACK_COLOURS)], "o"
        )
    ax.set_xlabel("objects per scene")
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(0, 100)
    ax.set_title("Closed-loop rollouts: episodes solved")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left")
    fig.tight_layout()
    return _png(fig)
