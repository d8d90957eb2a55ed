"""REPORT.md: our numbers and figures beside the paper's, formatted from the report's tables.

Every accuracy printed here comes from a results.parquet (or rollouts.parquet)
value through `percent`, so a reader, or a test, can recompute each cell from
the Parquet files.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from pantry import __version__, keys
from pantry.provenance import provenance
from pantry.report import paper
from pantry.report.collect import Sweep, base_name, ordered_models
from pantry.report.figures import BAND_CAPTION, confusion_matrices, row_normalised
from pantry.report.tables import dataset_rows, model_label, plural, summary_stats

CAPTIONS = {
    "fig6": "Test accuracy per epoch (paper figure 6)",
    "fig5": "Zero-shot accuracy per object count (paper figure 5)",
    "confusion": "Confusion matrices at the training object count",
    "rollout": "Rollout success per object count",
}
# What the drawing means, printed under each figure that has bands.
BAND_NOTES = {
    "fig6": BAND_CAPTION + "; dotted: the paper's level.",
    "fig5": BAND_CAPTION + "; markers at the measured object counts only; dotted: the paper's claim.",
    "rollout": BAND_CAPTION.replace("seeds", "runs") + "; markers at the measured object counts only.",
}


def percent(value: float | None) -> str:
    """An accuracy as REPORT.md prints it: a percentage with one decimal, '–' when missing."""
    if value is None or not math.isfinite(value):
        return "–"
    return f"{100 * value:.1f} %"


def ratio(value: float | None) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{value:.2f}"


def table(header: list[str], rows: Iterable[list[object]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return lines + [""]


def _values(rows: list[dict], key: str) -> str:
    """The distinct values of `key` in `rows`, sorted, comma-separated."""
    seen = sorted({r[key] for r in rows if r.get(key) is not None}, key=lambda v: (str(type(v)), v))
    return ", ".join(str(v) for v in seen) or "–"


def per_run(results: list[dict]) -> dict[str, dict]:
    """The first results row of every run (the per-run columns repeat on all its rows)."""
    runs: dict[str, dict] = {}
    for row in results:
        runs.setdefault(row["run"], row)
    return runs


def fresh_accuracy(results: list[dict], model: str) -> float | None:
    """Mean accuracy of `model`'s runs on fresh states (new episodes, another seed) at the
    object count each was trained on: what the test split claims, without the leak."""
    fresh = [
        r["accuracy"]
        for r in results
        if r["model"] == model
        and r["source"] == "eval"
        and r["train_n_objects"] is not None
        and r["n_objects"] == r["train_n_objects"]
    ]
    return sum(fresh) / len(fresh) if fresh else None


def final_accuracy_rows(results: list[dict]) -> list[list[object]]:
    """Per model: runs, seeds, epochs, split, test accuracy min/mean/max, the mean on fresh
    states, the paper's figure."""
    runs = list(per_run(results).values())
    rows = []
    for name in ordered_models(r["model"] for r in runs):
        mine = [r for r in runs if r["model"] == name]
        stats = summary_stats(r["test_accuracy"] for r in mine)
        claim = paper.TEST_ACCURACY.get(base_name(name))
        agrees = "" if claim is None or stats is None else ("yes" if claim.agrees(stats[1]) else "no")
        lo, mean, hi = stats if stats else (None, None, None)
        rows.append(
            [
                model_label(name),
                len(mine),
                _values(mine, "seed"),
                _values(mine, "epochs"),
                _values(mine, "split"),
                percent(lo),
                percent(mean),
                percent(hi),
                percent(fresh_accuracy(results, name)),
                claim.text if claim else "–",
                agrees,
            ]
        )
    return rows


def zero_shot_rows(results: list[dict], model: str) -> list[list[object]]:
    """Per object count: runs, graphs per run, accuracy min/mean/max, the paper's statement (GNN)."""
    mine = [r for r in results if r["model"] == model and r["source"] == "eval" and r["applicable"]]
    rows = []
    for n in sorted({r["n_objects"] for r in mine}):
        at_n = [r for r in mine if r["n_objects"] == n]
        stats = summary_stats(r["accuracy"] for r in at_n)
        lo, mean, hi = stats if stats else (None, None, None)
        note, agrees = "", ""
        if base_name(model) == "gnn":
            note = paper.zero_shot_note(n)
            if n in paper.ZERO_SHOT_RANGE and mean is not None:
                agrees = "yes" if paper.ZERO_SHOT_CLAIM.agrees(mean) else "no"
        rows.append(
            [n, len(at_n), _values(at_n, "n_graphs"), percent(lo), percent(mean), percent(hi), note, agrees]
        )
    return rows


def render(
    sweep: Sweep,
    results: list[dict],
    rollouts: list[dict],
    figures: dict[str, str],
    skipped: dict[str, str],
) -> str:
    """The whole of REPORT.md. `figures`: CAPTIONS key -> relative path; `skipped`: key -> why not drawn."""
    runs = per_run(results)
    models = ordered_models(r["model"] for r in runs.values())
    counts = ", ".join(f"{model_label(m)} {sum(r['model'] == m for r in runs.values())}" for m in models)
    out = [
        f"# Report: `{sweep.root.name}`",
        "",
        f"Sweep `{sweep.given}`: {len(runs)} runs ({counts}); {len(results)} rows in "
        f"[{keys.RESULTS_FILE}]({keys.RESULTS_FILE}). pantry {__version__}.",
        f"Every accuracy below is formatted from {keys.RESULTS_FILE}"
        + (" and rollouts.parquet." if rollouts else "."),
        "",
        "## Test accuracy beside the paper (section 4.2, figure 6)",
        "",
        f"Final test accuracy of each run, min / mean / max over its seeds "
        f"(the paper: {paper.PAPER_SEEDS} seeds). *agrees*: our mean is above the paper's bound (>) "
        f"or within {100 * paper.APPROX_TOLERANCE:.0f} points of its figure (≈). "
        "*split graph* is the paper's: it shuffles states, so states of one episode, one move "
        "apart, sit in both train and test, and the test accuracy leaks; *split episode* keeps "
        "episodes whole. *fresh* is the mean accuracy on fresh states (new episodes from "
        "another seed) at the training object count, the honest figure.",
        "",
        *table(
            ["model", "runs", "seeds", "epochs", "split", "min", "mean", "max", "fresh", "paper", "agrees"],
            final_accuracy_rows(results),
        ),
        *_figure(figures, skipped, "fig6"),
        "## Zero-shot accuracy per object count (sections 4.3-4.4, figure 5)",
        "",
    ]
    out += _zero_shot(results, models)
    out += _figure(figures, skipped, "fig5")
    out += _confusion(results) + _figure(figures, skipped, "confusion")
    if rollouts:
        out += _rollouts(rollouts) + _figure(figures, skipped, "rollout")
    out += _datasets(sweep)
    out += _configs(sweep, runs)
    if skipped:
        out += ["## Figures not drawn", ""]
        out += [f"- {CAPTIONS[key]}: {why}" for key, why in skipped.items()] + [""]
    out += _provenance(sweep)
    out += [f"- evaluation folders with no run in this sweep (ignored): {len(sweep.unmatched)}"] * bool(
        sweep.unmatched
    )
    return "\n".join(out).rstrip() + "\n"


def _made_by(facts: dict) -> str:
    """`pantry 0.1.0, commit abc123 (dirty)`: the code behind a provenance.json."""
    commit = facts.get("git_commit")
    code = (
        f"commit `{str(commit)[:12]}`{' (dirty)' if facts.get('git_dirty') else ''}" if commit else "no git"
    )
    return f"pantry {facts.get('pantry_version', '?')}, {code}"


def _provenance(sweep: Sweep) -> list[str]:
    """Who made the report and its runs: code version, git commit, command, overrides, experiment."""
    mine = provenance()
    out = ["## Provenance", "", f"- report written by {_made_by(mine)}"]
    if mine["command"]:
        out[-1] += f": `{mine['command']}`"
    if mine["experiment"]:
        out += [f"- experiment: `{mine['experiment']}`"]
    groups: dict[tuple, list[str]] = {}
    for run in sweep.runs:
        facts = run.provenance
        key = (_made_by(facts) if facts else "unknown (no provenance.json)", facts.get("experiment", ""))
        groups.setdefault(key, []).append(run.name)
    for (made_by, experiment), names in groups.items():
        tag = f", experiment `{experiment}`" if experiment else ""
        out += [f"- {plural(len(names), 'run')} trained with {made_by}{tag}"]
    commands = sorted({run.provenance.get("command", "") for run in sweep.runs} - {""})
    if commands:
        out += ["- training commands:", *[f"  - `{c}`" for c in commands[:20]]]
        if len(commands) > 20:
            out += [f"  - ... and {len(commands) - 20} more (each run's provenance.json)"]
    return out


def _figure(figures: dict[str, str], skipped: dict[str, str], key: str) -> list[str]:
    if key in figures:
        svg = figures[key].rsplit(".", 1)[0] + ".svg"
        note = f"*{BAND_NOTES[key]}* " if key in BAND_NOTES else ""
        return [f"![{CAPTIONS[key]}]({figures[key]})", "", f"{note}([SVG]({svg}))", ""]
    if key in skipped:
        return [f"*{CAPTIONS[key]}: not drawn, {skipped[key]}.*", ""]
    return []


def _zero_shot(results: list[dict], models: list[str]) -> list[str]:
    out = []
    evaluated = [m for m in models if any(r["model"] == m and r["source"] == "eval" for r in results)]
    for model in evaluated:
        mine = [r for r in results if r["model"] == model and r["source"] == "eval"]
        trained = _values(list(per_run(mine).values()), "train_n_objects")
        out += [f"### {model_label(model)} (trained on {trained} objects)", ""]
        out += table(
            ["objects", "runs", "graphs per run", "min", "mean", "max", "paper", "agrees"],
            zero_shot_rows(results, model),
        )
        skipped = sorted({r["n_objects"] for r in mine if not r["applicable"]})
        if skipped:
            counts = ", ".join(map(str, skipped))
            out += [f"Not applicable at {counts} objects: the model's input has a fixed size.", ""]
    if not evaluated:
        out += ["No run of the sweep has a zero-shot evaluation (`pantry evaluate`).", ""]
    tested = sorted({r["run"] for r in results if r["source"] == "test"})
    if tested:
        out += [
            f"{plural(len(tested), 'run')} without an evaluation appear in {keys.RESULTS_FILE} once, "
            "at their training object count, with their final test accuracy (source = test).",
            "",
        ]
    return out


def _confusion(results: list[dict]) -> list[str]:
    out = ["## Confusion at the training object count", ""]
    matrices = confusion_matrices(results)
    if not matrices:
        return out + ["No model has an evaluation at its training object count.", ""]
    out += ["Each true label's nodes by predicted label, summed over seeds (row-normalised).", ""]
    names = list(keys.LABEL_NAMES)
    rows = []
    for model, counts in matrices.items():
        share = row_normalised(counts)
        rows += [
            [model_label(model), t, *(percent(v) for v in share[i]), int(counts[i].sum())]
            for i, t in enumerate(names)
        ]
    return out + table(["model", "true \\ predicted", *names, "nodes"], rows)


def _rollouts(rollouts: list[dict]) -> list[str]:
    out = ["## Closed-loop rollouts", ""]
    groups: dict[tuple[str, str, int], list[dict]] = {}
    for r in rollouts:
        groups.setdefault((r["model"] or "", r["policy"], r["n_objects"]), []).append(r)
    rows = []
    for (model, policy, n), mine in sorted(groups.items()):
        success = summary_stats(r["success_rate"] for r in mine)
        steps = summary_stats(r["mean_steps_ratio"] for r in mine)
        illegal = summary_stats(r["illegal_move_rate"] for r in mine)
        rows.append(
            [
                model_label(model) if model else "–",
                policy,
                n,
                len(mine),
                sum(r["episodes"] for r in mine),
                percent(success[1] if success else None),
                ratio(steps[1] if steps else None),
                percent(illegal[1] if illegal else None),
            ]
        )
    header = ["model", "policy", "objects", "runs", "episodes", "success (mean)", "steps / expert"]
    header += ["illegal moves"]
    return out + table(header, rows)


def _datasets(sweep: Sweep) -> list[str]:
    rows = []
    for d in dataset_rows(sweep):
        if not d["found"]:
            rows.append([d["role"], f"`{d['path']}`", "(not found)", "", "", "", "", ""])
            continue
        mix = [f"{100 * d[name]:.1f} %" if d[name] is not None else "–" for name in keys.LABEL_NAMES]
        rows.append([d["role"], f"`{d['path']}`", d["n_objects"], d["graphs"], d["seed"], *mix])
    header = ["role", "dataset", "objects", "graphs", "seed", *keys.LABEL_NAMES]
    changed = [
        f"**Data changed since training:** run `{run.name}` trained on `{path}`, which holds other "
        "data now (its fingerprint differs from the one the run recorded); its numbers do not "
        "describe the dataset as it is."
        for run in sweep.runs
        for path in run.data_changed
    ]
    return ["## Datasets and their label mix", "", *table(header, rows), *(changed + [""] if changed else [])]


def _configs(sweep: Sweep, runs: dict[str, dict]) -> list[str]:
    out = ["## Configs and seeds", ""]
    rows = []
    for name in ordered_models(r["model"] for r in runs.values()):
        mine = [r for r in runs.values() if r["model"] == name]
        data = sorted({d for run in sweep.runs if run.model == name for d in _data(run.config)})
        rows.append(
            [
                model_label(name),
                len(mine),
                _values(mine, "seed"),
                _values(mine, "epochs"),
                _values(mine, "lr"),
                _values(mine, "batch_size"),
                _values(mine, "split"),
                _values(mine, "hidden"),
                _values(mine, "layers"),
                ", ".join(f"`{d}`" for d in data),
            ]
        )
    header = ["model", "runs", "seeds", "epochs", "lr", "batch size", "split", "hidden", "layers", "data"]
    out += table(header, rows)
    per = [
        [
            f"`{r['run']}`",
            model_label(r["model"]),
            r["seed"],
            percent(r["train_accuracy"]),
            percent(r["test_accuracy"]),
            percent(r["val_accuracy"]),
        ]
        for r in runs.values()
    ]
    return out + table(["run", "model", "seed", "train", "test", "val"], per)


def _data(config: dict) -> list[str]:
    data = config.get("data", [])
    return [data] if isinstance(data, str) else [str(d) for d in data]
