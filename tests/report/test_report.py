"""`pantry report`: results.parquet rows, the figures, REPORT.md's numbers and one-line errors."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import matplotlib.image
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pantry import __version__, keys
from pantry.cli.app import compose_config, to_schema
from pantry.dataset import write_dataset
from pantry.errors import PantryError
from pantry.evaluate.zero_shot import evaluate_run
from pantry.outputs import commit_output
from pantry.report import collect_sweep, write_report
from pantry.report import figures as draw
from pantry.report.markdown import percent
from pantry.report.write import FIGURE_FILES
from pantry.train.loop import train
from tests.conftest import generate_config

MODELS = ("gnn", "mlp", "baseline")
SEEDS = (0, 1)
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
RESULT_COLUMNS = [
    "run", "model", "seed", "split", "epochs", "lr", "batch_size", "hidden", "layers", "train_n_objects",
    "n_objects", "source", "applicable", "n_graphs", "accuracy", "loss",
    "recall_target", "recall_leave", "recall_intermediate", "train_accuracy", "test_accuracy", "val_accuracy",
    *[f"n_{t}_as_{p}" for t in keys.LABEL_NAMES for p in keys.LABEL_NAMES], "dataset", "evaluation",
]  # fmt: skip


def _evaluate(run: Path, data_root: Path, n_objects: str) -> None:
    overrides = [f"run={run}", f"n_objects={n_objects}", "n_graphs=40", f"data_root={data_root}"]
    evaluate_run(to_schema(compose_config("evaluate", [*overrides, "progress=false"])))


def _fake_rollout(folder: Path) -> list[dict]:
    """episodes.parquet as the rollout stage will write it (that stage does not exist yet)."""
    episodes = [
        {"episode": i, "n_objects": n, "policy": "masked", "success": i % 3 != 0, "steps": 6 + i % 2,
         "expert_steps": 5, "illegal_moves": int(i % 3 == 0), "reason": "solved" if i % 3 else "illegal_move"}
        for n in (5, 8)
        for i in range(6)
    ]  # fmt: skip
    with commit_output(folder, "rollout", overwrite=False) as staging:
        pq.write_table(pa.Table.from_pylist(episodes), staging / keys.EPISODES_FILE)
    return episodes


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    """2 seeds x 3 models x 3 epochs; gnn runs evaluated at 1 and 5 objects, mlp_s0 at 3 and 5."""
    root = tmp_path_factory.mktemp("report")
    data = root / "data" / "n5"
    write_dataset(data, generate_config("n_graphs=150", "seed=3"))
    sweep = root / "sweep"
    for model in MODELS:
        for seed in SEEDS:
            out = sweep / "train" / f"{model}_s{seed}"
            overrides = [f"model={model}", f"seed={seed}", "epochs=3", f"data={data}", f"out={out}"]
            train(to_schema(compose_config("train", [*overrides, "progress=false"])))
    for seed in SEEDS:
        _evaluate(sweep / "train" / f"gnn_s{seed}", root / "data" / "eval", "[1,5]")
    _evaluate(sweep / "train" / "mlp_s0", root / "data" / "eval", "[3,5]")
    _fake_rollout(sweep / "train" / "gnn_s0" / "rollout")
    return sweep


@pytest.fixture(scope="module")
def report(sweep: Path) -> tuple[Path, dict]:
    out = sweep / "report"
    return out, write_report(sweep, out)


def _results(report) -> list[dict]:
    return pq.read_table(report[0] / keys.RESULTS_FILE).to_pylist()


def test_results_hold_one_row_per_run_and_object_count(sweep: Path, report) -> None:
    table = pq.read_table(report[0] / keys.RESULTS_FILE)
    assert table.column_names == RESULT_COLUMNS
    rows = table.to_pylist()
    counts = {(r["run"], r["n_objects"]) for r in rows}
    assert len(counts) == len(rows) == report[1]["results_rows"] == 2 * 2 + 2 + 1 + 2
    assert report[1]["runs"] == len(MODELS) * len(SEEDS)
    by_run = {}
    for r in rows:
        by_run.setdefault(r["run"], {})[r["n_objects"]] = r
    assert set(by_run["train/gnn_s0"]) == {1, 5}
    assert set(by_run["train/mlp_s0"]) == {3, 5}
    assert by_run["train/mlp_s0"][3]["applicable"] is False and by_run["train/mlp_s0"][3]["accuracy"] is None
    evaluation = pq.read_table(sweep / "train" / "gnn_s1" / "eval" / keys.EVALUATION_FILE).to_pylist()
    for row in evaluation:
        ours = by_run["train/gnn_s1"][row["n_objects"]]
        assert ours["source"] == "eval" and ours["accuracy"] == row["accuracy"]
        assert ours["n_target_as_leave"] == row["n_target_as_leave"]
    for run in ("train/mlp_s1", "train/baseline_s0", "train/baseline_s1"):
        final = json.loads((sweep / run / keys.METRICS_JSON).read_text())
        (only,) = by_run[run].values()
        assert only["source"] == "test" and only["n_objects"] == only["train_n_objects"] == 5
        assert only["accuracy"] == final["test_accuracy"] == only["test_accuracy"]
        made = json.loads((sweep / run / keys.PROVENANCE_FILE).read_text())
        assert only["n_graphs"] == made["inputs"]["split_sizes"]["test"]
    assert {r["seed"] for r in rows} == set(SEEDS) and {r["epochs"] for r in rows} == {3}


def test_runs_are_found_recursively_in_the_papers_order(sweep: Path) -> None:
    found = collect_sweep(sweep)
    assert [r.name for r in found.runs] == [f"train/{m}_s{s}" for m in MODELS for s in SEEDS]
    assert [len(r.evaluations) for r in found.runs] == [1, 1, 1, 0, 0, 0]
    assert len(found.runs[0].rollouts) == 1 and not found.rollouts and not found.unmatched


def test_evaluation_outside_its_run_is_matched_and_partial_folders_are_ignored(sweep: Path, tmp_path) -> None:
    copy = tmp_path / "sweep"
    shutil.copytree(sweep / "train" / "gnn_s1", copy / "runs" / "gnn_s1")
    shutil.move(copy / "runs" / "gnn_s1" / "eval", copy / "evals" / "gnn_s1")  # matched by checkpoint hash
    shutil.copytree(sweep / "train" / "gnn_s0", copy / "runs" / ".gnn_s0.partial-123")  # a killed write
    found = collect_sweep(copy)
    assert [r.name for r in found.runs] == ["runs/gnn_s1"]
    assert [found.relative(e.path) for e in found.runs[0].evaluations] == ["evals/gnn_s1"]


@pytest.mark.parametrize(
    "name, size",
    [
        ("fig6", draw.FIGSIZE),
        ("fig5", draw.FIGSIZE),
        ("confusion", draw.WIDE_FIGSIZE),
        ("rollout", draw.FIGSIZE),
    ],
)
def test_figures_are_png_files_of_the_fixed_size(report, name: str, size: tuple[float, float]) -> None:
    path = report[0] / "figures" / FIGURE_FILES[name]
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    image = matplotlib.image.imread(path)
    assert image.shape[:2] == (round(size[1] * draw.DPI), round(size[0] * draw.DPI))
    assert image[..., :3].std() > 0.05  # something is drawn, not a blank canvas
    assert f"(figures/{FIGURE_FILES[name]})" in (report[0] / keys.REPORT_FILE).read_text()


def _stats(values: list[float]) -> list[str]:
    return [percent(min(values)), percent(float(np.mean(values))), percent(max(values))]


def _row(cells: list[object]) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def test_report_numbers_equal_those_recomputed_from_results(report) -> None:
    text = (report[0] / keys.REPORT_FILE).read_text()
    rows = _results(report)
    per_run = {r["run"]: r for r in rows}
    labels = {"gnn": "GNN", "mlp": "NN (MLP)", "baseline": "baseline"}
    paper = {"gnn": "> 95 %", "mlp": "≈ 80 %", "baseline": "≈ 62 %"}
    for model in MODELS:
        tests = [r["test_accuracy"] for r in per_run.values() if r["model"] == model]
        split = per_run[f"train/{model}_s0"]["split"]
        # fresh: the evaluation at each run's own training count (5 objects here), averaged
        fresh = [
            r["accuracy"]
            for r in rows
            if r["model"] == model and r["source"] == "eval" and r["n_objects"] == 5
        ]
        fresh_cell = percent(float(np.mean(fresh))) if fresh else "–"  # the baseline: no evaluation
        line = _row([labels[model], 2, "0, 1", 3, split, *_stats(tests), fresh_cell, paper[model]])
        assert line in text, line
    for n in (1, 5):
        accs = [r["accuracy"] for r in rows if r["model"] == "gnn" and r["n_objects"] == n]
        assert _row([n, 2, 40, *_stats(accs)]) in text
    mlp5 = next(r for r in rows if r["run"] == "train/mlp_s0" and r["n_objects"] == 5)
    assert _row([5, 1, 40, *_stats([mlp5["accuracy"]])]) in text
    assert "Not applicable at 3 objects" in text
    for r in per_run.values():
        cells = [f"`{r['run']}`", labels[r["model"]], r["seed"]]
        assert _row(cells + [percent(r[f"{s}_accuracy"]) for s in ("train", "test", "val")]) in text
    # every percentage in the report is one of ours, formatted the one way
    assert re.findall(r"\d+\.\d %", text) and not re.findall(r"\d+\.\d{2,} %", text)
    assert f"pantry {__version__}" in text


def test_confusion_is_summed_over_seeds_and_row_normalised(report) -> None:
    rows = [r for r in _results(report) if r["model"] == "gnn" and r["n_objects"] == 5]
    text = (report[0] / keys.REPORT_FILE).read_text()
    for t in keys.LABEL_NAMES:
        counts = [sum(r[f"n_{t}_as_{p}"] for r in rows) for p in keys.LABEL_NAMES]
        if sum(counts):
            assert _row(["GNN", t, *(percent(c / sum(counts)) for c in counts), sum(counts)]) in text
    assert list(draw.confusion_matrices(_results(report))) == ["gnn", "mlp"]  # baseline: never evaluated


def test_label_mix_of_training_and_evaluation_datasets(sweep: Path, report) -> None:
    text = (report[0] / keys.REPORT_FILE).read_text()
    info = json.loads((sweep.parent / "data" / "n5" / keys.INFO_FILE).read_text())
    mix = [f"{100 * info['label_fraction'][name]:.1f} %" for name in keys.LABEL_NAMES]
    assert _row(["train", f"`{sweep.parent / 'data' / 'n5'}`", 5, 150, 3, *mix]) in text
    assert len(re.findall(r"^\| eval \| `", text, flags=re.M)) == 3  # 1, 3 and 5 objects


def test_rollouts_table_and_section(sweep: Path, report) -> None:
    rows = pq.read_table(report[0] / keys.ROLLOUTS_FILE).to_pylist()
    assert [(r["run"], r["policy"], r["n_objects"], r["episodes"]) for r in rows] == [
        ("train/gnn_s0", "masked", 5, 6),
        ("train/gnn_s0", "masked", 8, 6),
    ]
    assert rows[0]["success_rate"] == pytest.approx(4 / 6)
    assert rows[0]["mean_steps_ratio"] == pytest.approx(np.mean([7, 6, 6, 7]) / 5)  # episodes 1, 2, 4, 5
    assert rows[0]["illegal_move_rate"] == pytest.approx(2 / 39)
    line = _row(["GNN", "masked", 5, 1, 6, percent(4 / 6), "1.30", percent(2 / 39)])
    assert line in (report[0] / keys.REPORT_FILE).read_text()


def test_metrics_json_holds_a_few_headline_numbers_per_stage(sweep: Path, report) -> None:
    """The report's metrics.json (DVC's one metrics file): recomputed here from each run's own
    metrics.json, the evaluations' parquet files and the fake rollout's episodes."""
    metrics = json.loads((report[0] / keys.METRICS_JSON).read_text())
    assert list(metrics) == ["test_accuracy", "accuracy_at_largest_n", "rollout_success"]
    for model in MODELS:
        finals = [
            json.loads((sweep / "train" / f"{model}_s{s}" / keys.METRICS_JSON).read_text()) for s in SEEDS
        ]
        assert metrics["test_accuracy"][model] == pytest.approx(np.mean([f["test_accuracy"] for f in finals]))

    def at(run: str, n: int) -> float:
        rows = pq.read_table(sweep / "train" / run / "eval" / keys.EVALUATION_FILE).to_pylist()
        return next(r["accuracy"] for r in rows if r["n_objects"] == n)

    # gnn: evaluated at 1 and 5, so 5; mlp_s0 at 3 (not applicable) and 5; the baseline never
    assert metrics["accuracy_at_largest_n"] == pytest.approx(
        {"gnn": np.mean([at("gnn_s0", 5), at("gnn_s1", 5)]), "mlp": at("mlp_s0", 5)}
    )
    assert metrics["rollout_success"] == pytest.approx({"masked_n5": 4 / 6, "masked_n8": 4 / 6})


def test_sweep_without_evaluations_skips_their_figures_and_says_so(sweep: Path, tmp_path) -> None:
    small = tmp_path / "sweep"
    shutil.copytree(sweep / "train" / "baseline_s0", small / "baseline_s0")
    out = tmp_path / "report"
    write_report(sweep, out)  # a report of the full sweep, with figure 5
    stale = out / "figures" / FIGURE_FILES["fig5"]
    assert stale.is_file()
    with pytest.raises(PantryError, match="overwrite=true"):
        write_report(small, out)  # a report of another sweep is not replaced by accident
    summary = write_report(small, out, overwrite=True)
    assert set(summary["skipped"]) == {"fig5", "confusion", "rollout"}
    assert not stale.exists() and (out / "figures" / FIGURE_FILES["fig6"]).is_file()
    assert not (out / keys.ROLLOUTS_FILE).exists()
    text = (out / keys.REPORT_FILE).read_text()
    assert "No run of the sweep has a zero-shot evaluation" in text
    assert "Zero-shot accuracy per object count (paper figure 5): not drawn" in text


def _one_line_error(sweep: Path, out: Path) -> str:
    with pytest.raises(PantryError) as err:
        write_report(sweep, out)
    message = str(err.value)
    assert "\n" not in message
    return message


def test_missing_or_empty_sweep_is_a_one_line_error(tmp_path) -> None:
    assert "does not exist" in _one_line_error(tmp_path / "nope", tmp_path / "out")
    (tmp_path / "empty" / "stuff").mkdir(parents=True)
    assert "holds no runs" in _one_line_error(tmp_path / "empty", tmp_path / "out")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "name, content",
    [(keys.METRICS_PARQUET, b"not parquet"), (keys.METRICS_JSON, b"{"), (keys.CHECKPOINT_FILE, b"junk")],
)
def test_corrupt_run_is_a_one_line_error_naming_the_run(sweep: Path, tmp_path, name: str, content: bytes):
    broken = tmp_path / "sweep"
    for run in ("gnn_s0", "mlp_s1"):
        shutil.copytree(sweep / "train" / run, broken / run)
    (broken / "mlp_s1" / name).write_bytes(content)
    message = _one_line_error(broken, tmp_path / "out")
    assert "'mlp_s1'" in message and name in message
    assert not (tmp_path / "out").exists()  # nothing written before the error


def test_stage_prints_where_it_wrote(sweep: Path, tmp_path, capsys) -> None:
    from pantry.cli import report as stage

    cfg = compose_config("report", [f"sweep={sweep}"])
    assert cfg.out == f"{sweep}/report"
    out = tmp_path / "cli"
    stage.run(compose_config("report", [f"sweep={sweep}", f"out={out}"]))
    printed = capsys.readouterr().out.strip()
    assert printed.count("\n") == 0 and str(out) in printed and "6 runs" in printed
    assert (out / keys.REPORT_FILE).is_file()
    with pytest.raises(PantryError, match="does not exist"):
        stage.run(compose_config("report", [f"sweep={tmp_path / 'nope'}"]))


def test_runs_of_one_model_with_other_settings_are_reported_apart(sweep: Path, tmp_path) -> None:
    """A sweep over model.aggr is two gnn variants, not one band mixing both."""
    mixed = tmp_path / "mixed"
    data = sweep.parent / "data" / "n5"
    for aggr in ("add", "mean"):
        out = mixed / f"gnn_{aggr}"
        overrides = [
            "model=gnn",
            f"model.aggr={aggr}",
            "epochs=2",
            f"data={data}",
            f"out={out}",
            "progress=false",
        ]
        train(to_schema(compose_config("train", overrides)))
    write_report(mixed, tmp_path / "out")
    rows = pq.read_table(tmp_path / "out" / keys.RESULTS_FILE).to_pylist()
    assert sorted(r["model"] for r in rows) == ["gnn aggr=add", "gnn aggr=mean"]
    report = (tmp_path / "out" / keys.REPORT_FILE).read_text()
    assert "| GNN (aggr=add) |" in report and "| GNN (aggr=mean) |" in report
