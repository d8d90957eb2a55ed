"""The report's figures: the paper's figures 5 and 6, confusion matrices, rollout success.

Each function takes the report's table rows and returns a matplotlib `Figure`, or
None when its data is absent so the caller can say so in REPORT.md; `png_bytes`
and `svg_bytes` render it. Figures are drawn on a bare `Figure` with the Agg
canvas: no pyplot state, no display needed.

How a series reads, in every figure: one colour and marker per model or policy
from one palette (`series_styles`), markers only where something was measured,
lines only between neighbouring object counts (n = 5 and n = 15 are not joined,
as nothing was measured between them), min..max over seeds as a band (or as a
bar at an isolated point), and the legend outside the axes so it hides no data.
"""

from __future__ import annotations

import io

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.backends.backend_svg import FigureCanvasSVG
from matplotlib.figure import Figure

from pantry import keys
from pantry.report import paper
from pantry.report.collect import base_name, ordered_models
from pantry.report.tables import CONFUSION_COLUMNS, model_label, plural, summary_stats

FIGSIZE = (6.4, 4.0)  # inches; at DPI this is 768 x 480 pixels, readable inline in REPORT.md
WIDE_FIGSIZE = (9.6, 3.6)  # the confusion matrices, side by side
CONFUSION_PANELS = 3  # at least this many panels, so a matrix has the same size in every report
DPI = 120
# Okabe & Ito's colour-blind-safe palette, each colour paired with its own marker, so
# series stay apart in greyscale too.
PALETTE = (
    ("#0072B2", "o"),  # blue
    ("#E69F00", "s"),  # orange
    ("#009E73", "^"),  # green
    ("#CC79A7", "D"),  # purple
    ("#D55E00", "v"),  # vermilion
    ("#56B4E9", "P"),  # sky blue
    ("#000000", "X"),  # black
    ("#F0E442", "*"),  # yellow
    ("#882255", "p"),  # wine (Tol's muted palette from here on)
    ("#44AA99", "<"),  # teal
    ("#999999", "h"),  # grey
    ("#117733", ">"),  # dark green
)
# Known models and policies keep their place in the palette in every figure.
PREFERRED = {"gnn": 0, "mlp": 1, "baseline": 6, "expert": 2, "masked": 3, "model": 4, "random": 5}
BAND_ALPHA = 0.2
BAND_CAPTION = "line: mean over seeds; band (or bar, at an isolated point): min to max over seeds"


def series_styles(names: list[str]) -> dict[str, tuple[str, str]]:
    """(colour, marker) per series name; no two names of one figure share a palette entry.

    More than len(PALETTE) series must share. A name's preferred entry is that of its first known word (`gnn` of `gnn / masked`); if a
    series before it took that entry, it takes the next free one.
    """
    used: set[int] = set()
    styles = {}
    for name in names:
        words = [w for w in name.replace("/", " ").split() if w in PREFERRED]
        start = PREFERRED[words[0]] if words else len(styles)
        index = next(
            i % len(PALETTE) for i in range(start, start + len(PALETTE)) if i % len(PALETTE) not in used
        )
        used.add(index)
        styles[name] = PALETTE[index]
    return styles


def png_bytes(fig: Figure) -> bytes:
    FigureCanvasAgg(fig)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=DPI, metadata={"Software": None})  # no version: reproducible bytes
    return buffer.getvalue()


def svg_bytes(fig: Figure) -> bytes:
    FigureCanvasSVG(fig)
    buffer = io.BytesIO()
    # A fixed salt and no date: the same figure gives the same SVG bytes.
    with matplotlib.rc_context({"svg.hashsalt": "pantry", "svg.fonttype": "none"}):
        fig.savefig(buffer, format="svg", metadata={"Date": None, "Creator": None})
    FigureCanvasAgg(fig)
    return buffer.getvalue()


def _new_figure(size: tuple[float, float] = FIGSIZE) -> Figure:
    return Figure(figsize=size, layout="constrained")


def _legend_outside(fig: Figure, ax) -> None:
    """The legend to the right of the axes, where it cannot cover a line or a band."""
    if ax.get_legend_handles_labels()[0]:
        fig.legend(loc="outside right upper", fontsize="small", frameon=False)


def _runs(x: np.ndarray, joined: bool) -> list[slice]:
    """Index ranges of x to draw as one connected piece: all of it, or neighbours only."""
    if joined:
        return [slice(0, len(x))]
    cuts = [0, *(np.nonzero(np.diff(x) > 1)[0] + 1).tolist(), len(x)]
    return [slice(a, b) for a, b in zip(cuts[:-1], cuts[1:])]


def _band(
    ax,
    groups: dict[int, list[float]],
    label: str,
    style: tuple[str, str],
    markers: bool,
    joined: bool,
    hollow: bool = False,
) -> None:
    """Mean line over min..max shading (the paper's presentation of its seeds), x ascending.

    `markers`: mark each measured x. `joined`: connect every point (a dense axis such
    as epochs); otherwise only points one apart, and an isolated point gets a bar.
    `hollow`: larger open markers behind the others (a reference series that would
    otherwise cover the points it shares with them).
    """
    colour, marker = style
    xs = sorted(groups)
    stats = [summary_stats(groups[x]) for x in xs]
    keep = [(x, s) for x, s in zip(xs, stats) if s is not None]
    if not keep:
        return
    x = np.array([k[0] for k in keep])
    lo, mean, hi = (np.array([k[1][i] for k in keep]) * 100 for i in range(3))
    for piece in _runs(x, joined):
        if piece.stop - piece.start > 1:
            ax.fill_between(x[piece], lo[piece], hi[piece], color=colour, alpha=BAND_ALPHA, linewidth=0)
            ax.plot(x[piece], mean[piece], color=colour, linewidth=1.5, label=None if markers else label)
            label = label if markers else None  # a line-only series is labelled once
        else:
            err = np.array([mean[piece] - lo[piece], hi[piece] - mean[piece]])
            ax.errorbar(x[piece], mean[piece], yerr=err, fmt="none", ecolor=colour, elinewidth=1.5, capsize=3)
    if markers:  # the markers, and the legend entry that shows colour and marker together
        face = {"markerfacecolor": "none", "markersize": 9, "zorder": 1} if hollow else {"markersize": 5}
        ax.plot(x, mean, color=colour, marker=marker, linestyle="none", label=label, **face)


def _percent_axis(ax, label: str) -> None:
    ax.set_ylabel(label)
    ax.set_ylim(-3, 103)  # a little room, so a series at 0 % or 100 % is not hidden by the frame
    ax.set_yticks(range(0, 101, 20))
    ax.grid(alpha=0.3)


def fig6_test_accuracy(curves: list[dict]) -> Figure | None:
    """Test accuracy per epoch, min/mean/max over seeds, one curve per model (the paper's figure 6)."""
    if not curves:
        return None
    fig = _new_figure()
    ax = fig.add_subplot()
    names = ordered_models(r["model"] for r in curves)
    styles = series_styles(names)
    for name in names:
        rows = [r for r in curves if r["model"] == name]
        groups: dict[int, list[float]] = {}
        for r in rows:
            groups.setdefault(r["epoch"], []).append(r["accuracy"])
        seeds = len({r["run"] for r in rows})
        _band(ax, groups, f"{model_label(name)} ({plural(seeds, 'seed')})", styles[name], False, True)
        claim = paper.TEST_ACCURACY.get(base_name(name))
        if claim is not None:  # the paper's level, for comparison
            ax.axhline(100 * claim.value, color=styles[name][0], linestyle=":", linewidth=1)
    ax.set_xlabel("epoch")
    _percent_axis(ax, "test accuracy (%)")
    ax.set_title("Test accuracy per epoch (paper fig. 6; dotted: paper)", fontsize="medium")
    _legend_outside(fig, ax)
    return fig


def fig5_zero_shot(results: list[dict]) -> Figure | None:
    """Zero-shot accuracy per object count, min/mean/max over seeds, per model (the paper's figure 5)."""
    rows = [r for r in results if r["source"] == "eval" and r["applicable"] and r["accuracy"] is not None]
    if not rows:
        return None
    fig = _new_figure()
    ax = fig.add_subplot()
    names = ordered_models(r["model"] for r in rows)
    styles = series_styles(names)
    for name in names:
        mine = [r for r in rows if r["model"] == name]
        groups: dict[int, list[float]] = {}
        for r in mine:
            groups.setdefault(r["n_objects"], []).append(r["accuracy"])
        seeds = len({r["run"] for r in mine})
        _band(ax, groups, f"{model_label(name)} ({plural(seeds, 'seed')})", styles[name], True, False)
    span = paper.ZERO_SHOT_RANGE
    level = 100 * paper.ZERO_SHOT_CLAIM.value
    ax.hlines(
        level,
        span[0],
        span[-1],
        colors="black",
        linestyles=":",
        linewidth=1,
        label=f"paper: GNN {paper.ZERO_SHOT_CLAIM.text}",
    )
    trained = sorted({r["train_n_objects"] for r in rows if r["train_n_objects"] is not None})
    for n in trained:
        ax.axvline(n, color="black", alpha=0.3, linewidth=1)
    ax.set_xlabel(
        "objects per scene" + (f" (grey line: trained on {', '.join(map(str, trained))})" if trained else "")
    )
    _percent_axis(ax, "accuracy (%)")
    ax.set_xticks(sorted({r["n_objects"] for r in rows} | set(span)))
    ax.set_title(
        "Zero-shot accuracy per object count (paper fig. 5)\nline: mean over seeds; band: min to max",
        fontsize="medium",
    )
    _legend_outside(fig, ax)
    return fig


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


def confusion_figure(results: list[dict]) -> Figure | None:
    """Row-normalised confusion matrix per model, summed over seeds at the training object count."""
    matrices = confusion_matrices(results)
    if not matrices:
        return None
    fig = _new_figure(WIDE_FIGSIZE)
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
    return fig


MODEL_FREE = ("expert", "random")  # policies that use no model


def rollout_success(rollouts: list[dict]) -> Figure | None:
    """Closed-loop success rate per object count, min/mean/max over runs, per model and policy."""
    if not rollouts:
        return None
    fig = _new_figure()
    ax = fig.add_subplot()

    # The expert and the random policy use no model: their series is the policy alone, not
    # "GNN / expert" (a rollout records the run it was started from, whatever the policy).
    def key(r: dict) -> tuple[str, str]:
        return ("" if r["policy"] in MODEL_FREE else r["model"] or ""), r["policy"]

    series = sorted({key(r) for r in rollouts}, key=lambda k: (k[1] not in MODEL_FREE, k))
    labels = {k: (f"{model_label(k[0])} / {k[1]}" if k[0] else k[1]) for k in series}
    styles = series_styles([f"{m} / {p}" if m else p for m, p in series])
    for (model, policy), style in zip(series, styles.values()):
        groups: dict[int, list[float]] = {}
        for r in rollouts:
            if key(r) == (model, policy):
                groups.setdefault(r["n_objects"], []).append(r["success_rate"])
        # the expert solves every scene: open markers at the back, so that they hide no
        # policy's that reach 100 % too
        _band(ax, groups, labels[(model, policy)], style, True, False, hollow=policy == "expert")
    ax.set_xlabel("objects per scene")
    ax.set_xticks(sorted({r["n_objects"] for r in rollouts}))
    _percent_axis(ax, "episodes solved (%)")
    ax.set_title(
        "Closed-loop rollouts: episodes solved\nline: mean over runs; band: min to max", fontsize="medium"
    )
    _legend_outside(fig, ax)
    return fig


def rollout_steps(rollouts: list[dict]) -> Figure | None:
    """Steps per solved episode over the expert's steps on the same scenes, per object count,
    one colour per model and policy (mean over rollout folders); 1 is the expert."""
    rows = [r for r in rollouts if r.get("mean_steps_ratio") is not None and r["policy"] != "expert"]
    if not rows:
        return None
    fig = _new_figure()
    ax = fig.add_subplot()
    series = sorted({(r["model"] or "", r["policy"]) for r in rows})
    styles = series_styles([f"{m} / {p}" if m else p for m, p in series])
    for (model, policy), (colour, marker) in zip(series, styles.values()):
        groups: dict[int, list[float]] = {}
        for r in rows:
            if (r["model"] or "", r["policy"]) == (model, policy):
                groups.setdefault(r["n_objects"], []).append(r["mean_steps_ratio"])
        xs = sorted(groups)
        label = f"{model_label(model)} / {policy}" if model else policy
        ax.plot(xs, [float(np.mean(groups[x])) for x in xs], color=colour, marker=marker, label=label)
    ax.axhline(1.0, color="black", linewidth=0.8, linestyle="--")
    ax.set_xlabel("objects per scene")
    ax.set_xticks(sorted({r["n_objects"] for r in rows}))
    ax.set_ylabel("steps / expert's steps (solved episodes)")
    ax.set_title("Closed-loop rollouts: plan length against the expert", fontsize="medium")
    _legend_outside(fig, ax)
    return fig


def learning_curve(rows: list[dict]) -> Figure | None:
    """Fresh-state accuracy against the number of training states, per model and object count
    (profile=beyond's learning curve; rows of OUT/curve/learning_curve.parquet)."""
    if not rows:
        return None
    fig = _new_figure()
    ax = fig.add_subplot()
    series = sorted({(r["model"], r["n_objects"]) for r in rows})
    names = [f"{model} / n = {n}" for model, n in series]
    for (model, n), name, style in zip(series, names, series_styles(names).values()):
        groups: dict[int, list[float]] = {}
        for r in rows:
            if (r["model"], r["n_objects"]) == (model, n):
                groups.setdefault(r["train_states"], []).append(r["accuracy"])
        _band(ax, groups, name, style, True, True)
    ax.set_xscale("log")
    ax.set_xlabel("training states (every count 1-10 mixed)")
    _percent_axis(ax, "fresh-state accuracy (%)")
    ax.set_ylim(50, 101)
    ax.set_title("Learning curve: accuracy on fresh states against training-set size", fontsize="medium")
    _legend_outside(fig, ax)
    return fig
