"""REPORT.md's beyond-the-paper section (profile=beyond): accuracy per object count of every
model side by side, the closed loop per policy with where failures come from, plans against
the shortest, the expert's intermediate strategies, and the wall time per stage.

Each table is drawn from files the protocol wrote: results.parquet rows, the rollouts'
metrics.json, OUT/optimal/*.parquet and OUT/stage_seconds.json; a missing file leaves its
table out.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pyarrow.parquet as pq

from pantry import keys
from pantry.config import MODEL_FACTS, check_world, model_facts
from pantry.errors import PantryError
from pantry.provenance import read_provenance
from pantry.report.collect import base_name
from pantry.report.markdown import percent, ratio, table
from pantry.report.tables import summary_stats

REFERENCE = "tree (reference)"  # the rule-based reference's column


def variant(run: str) -> str:
    """The conf/model option a run was trained with, from its folder (train/<option>_s<seed>)."""
    return run.rsplit("/", 1)[-1].rsplit("_s", 1)[0]


def reference_rows(sweep: Path) -> list[dict]:
    """OUT/reference/tree.parquet's rows (world, n_objects, n_graphs, accuracy, recalls), or []."""
    path = sweep / keys.REFERENCE_DIR / keys.TREE_TABLE
    return pq.read_table(path).to_pylist() if path.is_file() else []


def reference_info(sweep: Path) -> dict:
    path = sweep / keys.REFERENCE_DIR / keys.TREE_INFO
    return json.loads(path.read_text()) if path.is_file() else {}


def _model_names(results: list[dict]) -> dict[str, str]:
    """conf/model option of every evaluated run -> its ModelConfig name (relational_plus: relational),
    in the options' order."""
    names = {variant(r["run"]): base_name(r["model"]) for r in results if r["source"] == "eval"}
    return dict(sorted(names.items()))


def facts_lines(results: list[dict], sweep: Path) -> list[str]:
    """What each model of the section is handed (pantry.config.MODEL_FACTS, one source of truth)."""
    names = _model_names(results)
    if reference_rows(sweep):
        names[REFERENCE] = "tree"
    if not names:
        return []
    body = []
    for option, name in names.items():
        try:
            facts = model_facts(name)
        except PantryError:  # a model._target_ network of your own: poses, goals and sizes
            body.append([option, "your own network (poses, goals, sizes)", "any world (none built in)"])
            continue
        body.append([option, facts.sees, facts.serves()])
    return [
        "### What each model is handed",
        "",
        "*given the world's predicates*: pair relations computed by the world's own rules "
        "(overlap, hems in within the clearance, rests on, carries); *learns from geometry*: "
        "poses, goals, sizes and pairwise differences only. A model with a world constant built "
        "in refuses data and worlds of another value (train, evaluate and rollout alike).",
        "",
        *table(["model", "handed", "serves"], body),
    ]


def accuracy_lines(results: list[dict], sweep: Path | None = None) -> list[str]:
    rows = [r for r in results if r["source"] == "eval" and r["applicable"] and r["accuracy"] is not None]
    if not rows:
        return []
    models = sorted({variant(r["run"]) for r in rows})
    tree = {r["n_objects"]: r for r in reference_rows(sweep) if not r["world"]} if sweep else {}
    counts = sorted({r["n_objects"] for r in rows})
    body = []
    for n in counts:
        cells = []
        for m in models:
            stats = summary_stats(
                r["accuracy"] for r in rows if r["n_objects"] == n and variant(r["run"]) == m
            )
            cells.append(
                "–" if stats is None else f"{percent(stats[1])} ({percent(stats[0])}–{percent(stats[2])})"
            )
        if tree:
            cells.append(percent(tree[n]["accuracy"]) if n in tree else "–")
        body.append([n, *cells])
    seeds = {m: len({r["seed"] for r in rows if variant(r["run"]) == m}) for m in models}
    info = reference_info(sweep) if tree else {}
    note = (
        [
            f"*{REFERENCE}*: a decision tree of depth {info.get('depth')} with {info.get('leaves')} "
            f"leaves (CART, scikit-learn), fitted on the {info.get('nodes')} objects of the first "
            f"seed's {info.get('train_states')} training states, over geometric's inputs: per object "
            "its 11 features, the max and the sum of the 40 pair relations over its near neighbours, "
            "their count (pantry.evaluate.reference); scored on the same fresh states.",
            "",
        ]
        if tree
        else []
    )
    return [
        "### Fresh-state accuracy per object count, every model",
        "",
        "Mean (min–max) over seeds of the per-object accuracy on fresh states (new episodes, "
        f"another seed); seeds per model: {', '.join(f'{m} {k}' for m, k in seeds.items())}.",
        "",
        *note,
        *table(["objects", *models, *([REFERENCE] if tree else [])], body),
    ]


def _changes(changes: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in changes.items()) or "–"


def _histogram(shares: list[float]) -> str:
    return " / ".join(f"{100 * v:.1f}" for v in shares)


def worlds_lines(sweep: Path, results: list[dict]) -> list[str]:
    """Every first-seed model, unchanged, in worlds it was not trained in (OUT/worlds/)."""
    root = sweep / keys.WORLDS_DIR
    if not root.is_dir():
        return []
    names = _model_names(results)
    runs = sorted({r["run"] for r in results if r["source"] == "eval"})
    first = {}  # option -> the run folder name of its first seed
    for run in runs:
        first.setdefault(variant(run), run.rsplit("/", 1)[-1])
    tree = {r["world"]: r for r in reference_rows(sweep) if r["world"]}
    # the training world's own label shares: its states' labels, as every variant's labels.json has them
    measured = [json.loads(p.read_text()) for p in sorted(root.glob(f"*/{keys.WORLD_LABELS}"))]
    trained_here = next((m["training_states"]["label_share"] for m in measured), None)
    body = []
    folders = sorted((p for p in root.iterdir() if p.is_dir()), key=lambda p: (p.name != "training", p.name))
    for folder in folders:
        labels_path = folder / keys.WORLD_LABELS
        labels = json.loads(labels_path.read_text()) if labels_path.is_file() else {}
        world = labels.get("world")  # the training world's row has none: every model serves it
        ours = labels.get("variant_states", {})
        theirs = labels.get("training_states", {})
        cells = [
            folder.name,
            _changes(labels.get("changes", {})) if labels else "(trained here)",
            f"{percent(ours.get('relabelled_share'))} / {percent(theirs.get('relabelled_share'))}"
            if labels
            else "–",
            _histogram(ours["label_share"]) if ours else _histogram(trained_here) if trained_here else "–",
        ]
        for option, name in names.items():
            run = first.get(option)
            cells.append(
                _world_cell(folder / run if run else None, name, sweep / "train" / (run or ""), world)
            )
        if tree or reference_rows(sweep):
            row = tree.get(folder.name)
            if row is None and world is not None:
                cells.append("refused")
            else:
                cells.append(percent(row["accuracy"]) if row else "–")
        body.append(cells)
    if not body:
        return []
    header = ["world", "changes", "relabelled", "labels T / L / I (%)", *names]
    header += [f"{REFERENCE}, accuracy"] if reference_rows(sweep) else []
    return [
        "### Worlds no model was trained in",
        "",
        "Each model's first seed, not retrained, on fresh states and closed-loop episodes of "
        "worlds that differ from its training world in one respect: per cell the per-object "
        "accuracy / the closed-loop success (steps / expert's on solved episodes); *refused*: "
        "the model has that world's constant built in with another value. *relabelled*: the "
        "share of objects whose expert label changes when the same states are labelled under "
        "the other world's rules, the variant's states under the training world's / the training "
        "world's under the variant's (the rules read only the work area and the clearance); "
        "*labels*: the variant's share of target / leave / intermediate. Each cell on its own: "
        "`pantry generate world=table_large n_objects=N n_graphs=G seed=S OVERRIDES out=D`, "
        "`pantry evaluate run=RUN data=[D]` and `pantry rollout run=RUN world_from_run=false "
        "world=table_large OVERRIDES policy=P n_objects=N episodes=E seed=S` (OVERRIDES: the "
        "row's changes as `world.KEY=VALUE`, `world/objects=cubes` for the catalog, each "
        "`world.objects.NAME=[...]` times the factor for size_scale; N, G, E, P, S: the "
        "profile's world_objects, world_graphs, world_episodes, world_policy, world_seed; "
        "`pantry reproduce profile=beyond` runs them all).",
        "",
        *table(header, body),
    ]


def _world_cell(folder: Path | None, name: str, run: Path, world: dict | None) -> str:
    if folder is None:
        return "–"
    if world is not None and name in MODEL_FACTS:  # your own network has no world constant built in
        try:
            check_world(name, _model_config(run), world, "", "")
        except PantryError:
            return "refused"
    evaluation = folder / "eval" / keys.EVALUATION_FILE
    accuracy = pq.read_table(evaluation).to_pylist()[0]["accuracy"] if evaluation.is_file() else None
    rollout = next(iter(sorted(folder.glob("rollout_*/" + keys.METRICS_JSON))), None)
    closed = "–"
    if rollout is not None:
        metrics = json.loads(rollout.read_text())
        closed = f"{percent(metrics['success_rate'])} ({ratio(metrics.get('mean_steps_ratio'))})"
    return f"{percent(accuracy)} / {closed}"


def _model_config(run: Path) -> dict:
    """The model section of a run's config.yaml (written by pantry train), {} if unreadable."""
    from omegaconf import OmegaConf

    try:
        return dict(OmegaConf.to_container(OmegaConf.load(run / keys.CONFIG_YAML))["model"])
    except (OSError, KeyError, TypeError, ValueError):
        return {}


def rollout_lines(sweep: Path, figure: str | None = None) -> list[str]:
    found = []
    for path in sorted(sweep.glob("train/*/rollout_*/" + keys.METRICS_JSON)):
        # metrics.json holds the numbers; what was rolled out (policy, objects) is in provenance.json
        metrics = json.loads(path.read_text()) | read_provenance(path.parent).get("inputs", {})
        found.append((variant(path.parent.parent.name), metrics))
    if not found:
        return []
    body = []
    for model, m in sorted(found, key=lambda f: (f[1]["policy"], f[1]["n_objects"])):
        outcomes = m.get("outcomes", {})
        failures = ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items()) if k != "solved" and v) or "–"
        body.append(
            [
                m["policy"],
                model,
                m["n_objects"],
                m["episodes"],
                percent(m["success_rate"]),
                ratio(m.get("mean_steps_ratio")),
                percent(m.get("illegal_move_rate")),
                failures,
            ]
        )
    header = ["policy", "model", "objects", "episodes", "success", "steps / expert", "illegal", "failures"]
    return [
        "### Closed loop per policy and object count",
        "",
        "*failures*: episodes per outcome other than solved (loop: the step budget ran out after "
        "a state came back; step_budget: without one; illegal_move: the world refused a move; "
        "no_move: no legal move left). *steps / expert*: over solved episodes, on the same "
        "scenes as the expert's.",
        "",
        *([f"![steps against the expert]({figure})", ""] if figure else []),
        *table(header, body),
    ]


def _mean(values: list[float]) -> float | None:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return sum(finite) / len(finite) if finite else None


def optimal_lines(sweep: Path) -> list[str]:
    path = sweep / "optimal" / "plan_lengths.parquet"
    if not path.is_file():
        return []
    rows = pq.read_table(path).to_pylist()
    fixed = ("expert_steps", "optimal_steps")
    policies = sorted(k.removesuffix("_steps") for k in rows[0] if k.endswith("_steps") and k not in fixed)
    body = []
    for n in sorted({r["n_objects"] for r in rows}):
        mine = [r for r in rows if r["n_objects"] == n and r["optimal_steps"]]
        cells = [n, len(mine)]
        cells.append(ratio(_mean([r["expert_steps"] / r["optimal_steps"] for r in mine])))
        cells.append(percent(_mean([float(r["expert_steps"] > r["optimal_steps"]) for r in mine])))
        cells.append(f"{_mean([r['expert_parkings'] for r in mine]) or 0:.2f}")
        for p in policies:
            solved = [r for r in mine if r[f"{p}_steps"] is not None]
            cells.append(
                f"{ratio(_mean([r[f'{p}_steps'] / r['optimal_steps'] for r in solved]))} ({len(solved)} solved)"
            )
        body.append(cells)
    header = [
        "objects",
        "scenes",
        "expert / optimal",
        "expert longer",
        "expert parkings",
        *(f"{p} / optimal" for p in policies),
    ]
    return [
        "### Plans against the shortest (n ≤ 6)",
        "",
        "Shortest plans by A* over moves to goals and to the expert's intermediate poses "
        "(staging and nearest free), each checked by the transition function "
        "(`pantry.expert.optimal`). *expert longer*: share of scenes where the expert's plan "
        "has more moves than the shortest; the extra moves are parkings a better order avoids.",
        "",
        *table(header, body),
    ]


def strategy_lines(sweep: Path) -> list[str]:
    path = sweep / "optimal" / "strategies.parquet"
    if not path.is_file():
        return []
    rows = pq.read_table(path).to_pylist()
    body = []
    for n in sorted({r["n_objects"] for r in rows}):
        for strategy in ("staging", "nearest_free"):
            mine = [r for r in rows if r["n_objects"] == n and r["strategy"] == strategy]
            if mine:
                steps, metres = _mean([r["steps"] for r in mine]), _mean([r["travel_m"] for r in mine])
                body.append([n, strategy, len(mine), f"{steps:.2f}", f"{metres:.2f}"])
    return [
        "### The expert's intermediate poses: staging strip against nearest free",
        "",
        *table(["objects", "strategy", "scenes", "mean steps", "mean travel (m)"], body),
    ]


def learning_curve_rows(sweep: Path) -> list[dict]:
    """OUT/curve/learning_curve.parquet's rows (model, train_states, n_objects, accuracy, epochs)."""
    path = sweep / keys.CURVE_DIR / keys.LEARNING_CURVE_FILE
    return pq.read_table(path).to_pylist() if path.is_file() else []


def curve_lines(sweep: Path, figure: str | None = None) -> list[str]:
    rows = learning_curve_rows(sweep)
    if not rows:
        return []
    counts = sorted({r["n_objects"] for r in rows})
    body = []
    for model in sorted({r["model"] for r in rows}):
        for states in sorted({r["train_states"] for r in rows if r["model"] == model}):
            mine = {r["n_objects"]: r for r in rows if r["model"] == model and r["train_states"] == states}
            epochs = next(iter(mine.values()))["epochs"]
            body.append(
                [model, states, epochs, *(percent(mine[n]["accuracy"]) if n in mine else "–" for n in counts)]
            )
    shown = [f"![learning curve]({figure})", ""] if figure else []
    return [
        "### Learning curve",
        "",
        "Fresh-state accuracy of seed 0 against the number of states generated for training "
        "(every count 1–10, the same share each; 70 % of them form the training split); smaller "
        "sets train for more epochs (about the largest's optimiser steps, at most 4x its epochs).",
        "",
        *shown,
        *table(["model", "training states", "epochs", *(f"n={n}" for n in counts)], body),
    ]


def timing_lines(sweep: Path) -> list[str]:
    path = sweep / "stage_seconds.json"
    if not path.is_file():
        return []
    seconds = json.loads(path.read_text())
    cpu = {k.removesuffix(", CPU"): v for k, v in seconds.items() if k.endswith(", CPU")}
    body = [
        [k, f"{v:.1f}", f"{cpu[k]:.1f}" if k in cpu else "–"]
        for k, v in seconds.items()
        if not k.endswith(", CPU")
    ]
    return [
        "### Wall and CPU time per stage",
        "",
        "Wall seconds of each stage (stages overlap on the workers; on a shared machine they "
        "say how busy it was) and the CPU seconds its jobs took in the workers (or in the "
        "protocol's own process for its serial stages); `train M, per epoch` and `train M, CPU "
        "per run`: each model's training alone, wall per epoch and CPU per run.",
        "",
        *table(["stage", "wall s", "CPU s"], body),
    ]


def beyond_section(
    sweep: Path, results: list[dict], curve_figure: str | None = None, steps_figure: str | None = None
) -> list[str]:
    """The section's lines, or none when the sweep holds nothing beyond the paper's protocol."""
    parts = [optimal_lines(sweep), strategy_lines(sweep), curve_lines(sweep, curve_figure)]
    # profile=beyond's own files; the unseen worlds' come early, so that `pantry report` of a
    # protocol still running shows what is done
    beyond = ("stage_seconds.json", keys.WORLDS_DIR, keys.REFERENCE_DIR)
    if not any(parts) and not any((sweep / name).exists() for name in beyond):
        return []
    from pantry.report.goals import goals_lines, recall_lines, training_lines

    parts = [
        facts_lines(results, sweep),
        training_lines(sweep),
        accuracy_lines(results, sweep),
        recall_lines(results),
        goals_lines(sweep, results),
        worlds_lines(sweep, results),
        rollout_lines(sweep, steps_figure),
        *parts,
        timing_lines(sweep),
    ]
    lines = ["## Beyond the paper", ""]
    for part in parts:
        lines += part
    return lines
