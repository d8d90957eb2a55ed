"""REPORT.md's issue-21 rows (profile=beyond): how each main run was trained, the per-class
recall of every model, and model=learned's figures against the goals issue 21 sets, each with
the command that makes it on its own.

Every cell comes from files the protocol wrote: each run's config.yaml and provenance.json,
results.parquet rows, the rollouts' metrics.json and provenance.json, OUT/stage_seconds.json.
A missing file leaves its row's cell as '–' (and the goal unmet), never a guess.
"""

from __future__ import annotations

import dataclasses
import json
import shlex
from pathlib import Path

from pantry import keys
from pantry.config import MODEL_FACTS, TrainConfig
from pantry.paths import resolve_recorded
from pantry.provenance import read_provenance
from pantry.report.markdown import percent, table
from pantry.report.tables import RECALL_COLUMNS, summary_stats

GOAL_MODEL = "learned"  # the conf/model option issue 21 sets its goals for
# Issue 21's goals for a model that learns the geometry itself (its text, not measured here):
# fresh accuracy at least this at every count in the range; closed loop policy=masked at least
# this success rate over at least this many episodes at the count; steps at most 1.01x the
# expert's; training from at most 200k states of at most 10 objects in at most 30 min.
ACCURACY_GOALS = (
    (range(1, 21), 0.995),
    (range(30, 31), 0.99),
    (range(50, 51), 0.99),
    (range(100, 101), 0.98),
)
CLOSED_LOOP_GOALS = ((15, 500, 0.995), (50, 200, 0.99), (100, 200, 0.97))
STEPS_GOAL = 1.01
MAX_TRAIN_STATES, MAX_TRAIN_OBJECTS, MAX_TRAIN_SECONDS = 200_000, 10, 30 * 60
TRAIN_DEFAULTS = TrainConfig(data=["-"])  # what `pantry train` takes when an option is not given
# what decides the weights; where they go, how progress shows and the nested model (its
# conf/model option) and evaluation are not `key=value` options of this command
NOT_IN_COMMAND = {"data", "model", "evaluate", "out", "progress", "overwrite", "resume", "rerun", "rerun_url"}
COMMAND_KEYS = tuple(f.name for f in dataclasses.fields(TrainConfig) if f.name not in NOT_IN_COMMAND)


def variant(run: str) -> str:
    return run.rsplit("/", 1)[-1].rsplit("_s", 1)[0]


def _config(run: Path) -> dict:
    from omegaconf import OmegaConf

    try:
        return dict(OmegaConf.to_container(OmegaConf.load(run / keys.CONFIG_YAML)))
    except (OSError, TypeError, ValueError):
        return {}


def train_command(run: Path, option: str) -> str:
    """`pantry train model=OPTION data=[...] ...` that trains run folder `run` on its own: the
    options its config.yaml records where they differ from `pantry train`'s defaults."""
    config = _config(run)
    if not config:
        return "–"
    words = ["pantry", "train", f"model={option}", f"data=[{','.join(config.get('data', []))}]"]
    for key in COMMAND_KEYS:
        if key in config and (key == "seed" or config[key] != getattr(TRAIN_DEFAULTS, key)):
            words.append(f"{key}={config[key]}")
    return shlex.join(words)


def rollout_command(inputs: dict, run: str) -> str:
    """`pantry rollout run=RUN policy=P n_objects=N episodes=E seed=S` of a rollout's provenance
    (in the run's own world, as the rollout's default world_from_run=true takes it)."""
    words = ["pantry", "rollout", f"run={run}"]
    words += [f"{k}={inputs[k]}" for k in ("policy", "n_objects", "episodes", "seed") if k in inputs]
    return shlex.join(words)


def _main_runs(sweep: Path) -> list[Path]:
    return sorted(p for p in (sweep / "train").glob("*_s*") if (p / keys.CONFIG_YAML).is_file())


def _stage_seconds(sweep: Path) -> dict[str, float]:
    path = sweep / "stage_seconds.json"
    return json.loads(path.read_text()) if path.is_file() else {}


def _train_states(run: Path) -> int | None:
    """States the run's datasets hold (provenance.json's split sizes), None when unknown."""
    sizes = read_provenance(run).get("inputs", {}).get("split_sizes") or {}
    return sum(sizes.values()) if sizes else None


def _max_objects(run: Path, config: dict) -> int | None:
    """The largest scene among the run's datasets (their info.json), None when one is unreadable."""
    from pantry.dataset import read_info

    counts = []
    for path in config.get("data", []):
        try:
            counts.append(int(read_info(resolve_recorded(path, run))["config"]["n_objects"]))
        except (OSError, KeyError, TypeError, ValueError):
            return None
    return max(counts) if counts else None


def training_lines(sweep: Path) -> list[str]:
    """One row per model: states, object counts, epochs, seeds, wall and CPU time of training."""
    runs = _main_runs(sweep)
    if not runs:
        return []
    seconds = _stage_seconds(sweep)
    by_option: dict[str, list[Path]] = {}
    for run in runs:
        by_option.setdefault(variant(str(run)), []).append(run)
    body, commands = [], []
    for option, mine in sorted(by_option.items()):
        config = _config(mine[0])
        facts = MODEL_FACTS.get(config.get("model", {}).get("name", option))
        per_epoch = seconds.get(f"train {option}, per epoch")
        cpu = seconds.get(f"train {option}, CPU per run")
        body.append(
            [
                option,
                facts.sees if facts else "–",
                _train_states(mine[0]) or "–",
                _max_objects(mine[0], config) or "–",
                config.get("epochs", "–"),
                len(mine),
                "–" if per_epoch is None else f"{per_epoch * config.get('epochs', 0):.1f}",
                "–" if cpu is None else f"{cpu:.1f}",
            ]
        )
        commands.append(f"- {option}: `{train_command(mine[0], option)}`")
    return [
        "### Training runs",
        "",
        "Per model: the states its datasets hold (training, validation and test splits), the "
        "largest scene, epochs, seeds; wall and CPU seconds of one run's training (one torch "
        "thread; empty where the runs were trained before this protocol run). Each run on its "
        "own (seed 0; `pantry generate world=table_large n_objects=N n_graphs=G seed=0 out=D` "
        "makes each dataset D):",
        "",
        *commands,
        "",
        *table(["model", "handed", "states", "max objects", "epochs", "seeds", "train s", "CPU s"], body),
    ]


def _eval_rows(results: list[dict]) -> list[dict]:
    return [r for r in results if r["source"] == "eval" and r["applicable"] and r["accuracy"] is not None]


def recall_lines(results: list[dict]) -> list[str]:
    """Recall per true class (target / leave / intermediate), mean over seeds, every model."""
    rows = _eval_rows(results)
    if not rows:
        return []
    models = sorted({variant(r["run"]) for r in rows})
    body = []
    for n in sorted({r["n_objects"] for r in rows}):
        cells = []
        for m in models:
            mine = [r for r in rows if r["n_objects"] == n and variant(r["run"]) == m]
            means = [summary_stats(r[c] for r in mine) for c in RECALL_COLUMNS]
            cells.append(" / ".join("–" if s is None else f"{100 * s[1]:.1f}" for s in means))
        body.append([n, *cells])
    return [
        "### Recall per class on fresh states",
        "",
        "Per cell the recall (%) of true target / leave / intermediate objects (mean over "
        "seeds), the same fresh states as the accuracy table; `intermediate` is the rare class "
        "that planning depends on.",
        "",
        *table(["objects", *models], body),
    ]


def _rollouts(sweep: Path, option: str) -> dict[tuple[str, int], dict]:
    """(policy, objects) -> metrics.json | provenance inputs of `option`'s first seed's rollouts."""
    found = {}
    for path in sorted(sweep.glob(f"train/{option}_s*/rollout_*/{keys.METRICS_JSON}")):
        inputs = read_provenance(path.parent).get("inputs", {})
        metrics = json.loads(path.read_text()) | inputs | {"folder": path.parent}
        found.setdefault((inputs.get("policy"), inputs.get("n_objects")), metrics)
    return found


def _percent2(value: float | None) -> str:
    """Two decimals: 99.46 % must not read as the 99.5 % it misses."""
    return "–" if value is None else f"{100 * value:.2f} %"


def _met(ok: bool | None) -> str:
    return "–" if ok is None else "yes" if ok else "**no**"


def goals_lines(sweep: Path, results: list[dict], option: str = GOAL_MODEL) -> list[str]:
    """`option`'s figures against issue 21's goals, one row per goal, with its command."""
    rows = [r for r in _eval_rows(results) if variant(r["run"]) == option]
    run = sweep / "train" / f"{option}_s0"
    if not rows or not (run / keys.CONFIG_YAML).is_file():
        return []
    config = _config(run)
    body = []
    states, largest = _train_states(run), _max_objects(run, config)
    body.append(
        [
            f"training states ≤ {MAX_TRAIN_STATES:,}, scenes ≤ {MAX_TRAIN_OBJECTS} objects",
            f"{states or '–'} states, ≤ {largest or '–'} objects",
            _met(
                None
                if states is None or largest is None
                else states <= MAX_TRAIN_STATES and largest <= MAX_TRAIN_OBJECTS
            ),  # fmt: skip
        ]
    )
    seconds = _stage_seconds(sweep)
    cpu = seconds.get(f"train {option}, CPU per run")
    body.append(
        [
            f"training ≤ {MAX_TRAIN_SECONDS // 60} min (CPU of one training thread)",
            "–" if cpu is None else f"{cpu / 60:.1f} min CPU",
            _met(None if cpu is None else cpu <= MAX_TRAIN_SECONDS),
        ]
    )
    for counts, goal in ACCURACY_GOALS:
        by_n = {
            n: summary_stats(r["accuracy"] for r in rows if r["n_objects"] == n)
            for n in counts
            if any(r["n_objects"] == n for r in rows)
        }
        label = f"n = {counts[0]}–{counts[-1]}" if len(counts) > 1 else f"n = {counts[0]}"
        missing = [n for n in counts if n not in by_n]
        if not by_n:
            body.append([f"fresh accuracy ≥ {percent(goal)} at {label}", "not measured", "–"])
            continue
        worst_n = min(by_n, key=lambda n: by_n[n][0])
        worst = by_n[worst_n][0]
        seen = f"lowest {_percent2(worst)} (n = {worst_n}, min over seeds)"
        if missing:
            seen += f"; not measured at n = {', '.join(map(str, missing))}"
        body.append(
            [f"fresh accuracy ≥ {percent(goal)} at {label}", seen, _met(worst >= goal and not missing)]
        )
    rollouts = _rollouts(sweep, option)
    commands = []
    for n, episodes, goal in CLOSED_LOOP_GOALS:
        got = rollouts.get(("masked", n))
        if got is None:
            body.append(
                [f"closed loop masked ≥ {percent(goal)} of {episodes} episodes at n = {n}", "not run", "–"]
            )
            continue
        rate, ran = got.get("success_rate"), got.get("episodes", 0)
        body.append(
            [
                f"closed loop masked ≥ {percent(goal)} of {episodes} episodes at n = {n}",
                f"{_percent2(rate)} of {ran}",
                _met(rate is not None and rate >= goal and ran >= episodes),
            ]
        )
        commands.append(f"- n = {n}: `{rollout_command(got, str(run))}`")
    for policy in ("masked", "ordered"):
        steps = {n: m.get("mean_steps_ratio") for (p, n), m in sorted(rollouts.items()) if p == policy}
        if steps:
            shown = ", ".join("–" if v is None else f"{v:.3f} at n = {n}" for n, v in steps.items())
            ok = all(v is not None and v <= STEPS_GOAL for v in steps.values())
            body.append([f"mean steps ≤ {STEPS_GOAL:.2f}x the expert's ({policy})", shown, _met(ok)])
    return [
        f"### Issue 21's goals: {option} (learns from geometry)",
        "",
        f"{option}'s seed 0 against each goal of issue 21; accuracy from the fresh-state table "
        "above, the closed loop on fresh scenes (the world's transition function judges every "
        "move; steps over the expert's on the same solved scenes). Training on its own: "
        f"`{train_command(run, option)}`; the closed loop on its own:",
        "",
        *(commands + [""] if commands else []),
        *table(["goal (issue 21)", "measured", "met"], body),
    ]
