"""The report's figures read right: distinct styles, no invented lines, legends off the data."""

from __future__ import annotations

import os

import numpy as np
import pytest
from matplotlib.colors import to_hex

from pantry.report import figures as draw
from pantry.report import write


def _eval_rows() -> list[dict]:
    rows = []
    for model in ("gnn", "mlp", "baseline", "gnn aggr=mean"):
        for seed in range(3):
            for n in (1, 2, 3, 5, 15):
                rows.append(
                    {
                        "source": "eval",
                        "applicable": True,
                        "accuracy": 0.5 + 0.01 * seed + 0.01 * n,
                        "model": model,
                        "n_objects": n,
                        "run": f"{model}_s{seed}",
                        "train_n_objects": 5,
                    }
                )
    return rows


def _rollout_rows() -> list[dict]:
    rows = []
    for model, policy in (
        ("", "expert"),
        ("gnn", "masked"),
        ("gnn", "model"),
        ("mlp", "masked"),
        ("", "random"),
    ):
        for n in (5, 15):
            for run in range(2):
                rate = 1.0 if policy == "expert" else 0.3 + 0.1 * run
                rows.append(
                    {"model": model, "policy": policy, "n_objects": n, "success_rate": rate, "run": run}
                )
    return rows


def _curves() -> list[dict]:
    return [
        {"model": m, "epoch": e, "accuracy": 0.4 + 0.005 * e, "run": f"{m}{s}"}
        for m in ("gnn", "mlp", "baseline")
        for s in range(2)
        for e in range(0, 51, 5)
    ]


FIGURES = {
    "fig5": lambda: draw.fig5_zero_shot(_eval_rows()),
    "rollout": lambda: draw.rollout_success(_rollout_rows()),
    "fig6": lambda: draw.fig6_test_accuracy(_curves()),
}


@pytest.mark.parametrize("name", sorted(FIGURES))
def test_no_two_series_share_a_colour_or_marker(name: str) -> None:
    fig = FIGURES[name]()
    (legend,) = fig.legends
    handles = [
        h for h, t in zip(legend.legend_handles, legend.get_texts()) if not t.get_text().startswith("paper")
    ]
    colours = [to_hex(h.get_color()) for h in handles]
    assert len(handles) >= 3 and len(set(colours)) == len(colours)
    if name != "fig6":  # fig6 is lines only: its epochs are dense
        markers = [h.get_marker() for h in handles]
        assert len(set(markers)) == len(markers)


@pytest.mark.parametrize("name", sorted(FIGURES))
def test_the_legend_sits_outside_the_axes(name: str) -> None:
    fig = FIGURES[name]()
    draw.png_bytes(fig)  # lays the figure out
    renderer = fig.canvas.get_renderer()
    legend_box = fig.legends[0].get_window_extent(renderer)
    axes_box = fig.axes[0].get_window_extent(renderer)
    assert legend_box.x0 >= axes_box.x1 - 1  # to the right of the plotting area


def test_no_line_joins_object_counts_that_were_not_measured_between() -> None:
    """n = 5 and n = 15 are both measured, nothing in between: no line may span them."""
    fig = draw.rollout_success(_rollout_rows())
    for line in fig.axes[0].get_lines():
        x = np.asarray(line.get_xdata(), dtype=float)
        if line.get_linestyle() not in ("None", "none", "") and len(x) > 1:
            assert np.all(np.diff(x) <= 1), f"{line.get_label()} joins {x}"
    fig5 = draw.fig5_zero_shot(_eval_rows())
    joined = [
        np.asarray(line.get_xdata(), dtype=float)
        for line in fig5.axes[0].get_lines()
        if line.get_linestyle() not in ("None", "none", "") and len(line.get_xdata()) > 1
    ]
    assert any(list(x) == [1, 2, 3] for x in joined)  # neighbours are joined
    assert all(np.all(np.diff(x) <= 1) for x in joined)  # 3 -> 5 and 5 -> 15 are not


def test_markers_only_at_measured_points() -> None:
    fig = draw.fig5_zero_shot(_eval_rows())
    for line in fig.axes[0].get_lines():
        if line.get_marker() not in ("None", "none", "", None):
            assert set(np.asarray(line.get_xdata(), dtype=float)) <= {1, 2, 3, 5, 15}


def test_expert_at_100_percent_is_inside_the_frame() -> None:
    fig = draw.rollout_success(_rollout_rows())
    low, high = fig.axes[0].get_ylim()
    assert high > 100 and low < 0


def test_svg_is_reproducible_and_png_is_png() -> None:
    first, second = draw.svg_bytes(FIGURES["fig5"]()), draw.svg_bytes(FIGURES["fig5"]())
    assert first.startswith(b"<?xml") and first == second
    assert draw.png_bytes(FIGURES["fig5"]())[:8] == b"\x89PNG\r\n\x1a\n"


def test_styles_prefer_each_models_entry_and_never_repeat() -> None:
    styles = draw.series_styles(["gnn / masked", "gnn / model", "expert", "mlp / masked"])
    assert styles["gnn / masked"] == draw.PALETTE[draw.PREFERRED["gnn"]]
    assert styles["expert"] == draw.PALETTE[draw.PREFERRED["expert"]]
    assert len(set(styles.values())) == 4


def test_figures_rendered_beside_a_forked_child_are_the_bytes_rendered_alone(monkeypatch) -> None:
    if not hasattr(os, "fork"):
        pytest.skip("no fork on this platform: the report renders everything itself")
    forks = []
    real_fork = os.fork

    def counted() -> int:
        forks.append(1)
        return real_fork()

    monkeypatch.setattr(os, "fork", counted)
    monkeypatch.setattr(write, "only_thread", lambda: True)  # pytest's own threads aside
    drawn = {name: make() for name, make in FIGURES.items()} | {"missing": None}
    pngs, svgs = write._rendered(drawn)
    assert forks == [1]
    assert pngs["missing"] is None and svgs["missing"] is None
    for name, make in FIGURES.items():
        fig = make()  # drawn anew and rendered in this process alone: PNG, then SVG
        assert pngs[name] == draw.png_bytes(fig), name
        assert svgs[name] == draw.svg_bytes(fig), name


def test_the_rollout_legend_names_model_free_policies_alone_and_says_what_the_band_is() -> None:
    rollouts = [
        {"model": "gnn", "policy": p, "n_objects": n, "success_rate": s, "run": "gnn_s0"}
        for p, n, s in [("expert", 5, 1.0), ("masked", 5, 1.0), ("expert", 15, 1.0), ("masked", 15, 0.4)]
    ]
    fig = draw.rollout_success(rollouts)
    (legend,) = fig.legends
    assert sorted(t.get_text() for t in legend.get_texts()) == ["GNN / masked", "expert"]
    (ax,) = fig.axes
    assert "band: min to max" in ax.get_title()
    expert = [line for line in ax.lines if line.get_label() == "expert"][0]
    assert expert.get_markerfacecolor() == "none"  # open: the masked policy's 100 % shows inside it


def test_fig5_says_what_its_band_is() -> None:
    results = [
        {"model": "gnn", "source": "eval", "applicable": True, "accuracy": a, "n_objects": n, "run": r,
         "train_n_objects": 5}
        for r, a in (("gnn_s0", 0.8), ("gnn_s1", 0.7)) for n in (5, 6)
    ]  # fmt: skip
    (ax,) = draw.fig5_zero_shot(results).axes
    assert "line: mean over seeds; band: min to max" in ax.get_title()
