"""Gather a sweep's runs, with their evaluations and rollouts, from the files the stages wrote.

A run is any folder under the sweep whose manifest (`.pantry-output.json`, see
pantry.outputs) says `train`: only a finished run has one. Evaluation and
rollout folders are found by their manifests too and belong to the run folder
they sit in; one that sits elsewhere is matched by the checkpoint hash or run
path in its `provenance.json`.
Anything unreadable stops the report with one line naming the folder, rather
than a report that silently leaves a run out.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from pantry import keys
from pantry.dataset import fingerprint, read_info
from pantry.errors import PantryError
from pantry.outputs import OLD_TAG, locate, read_manifest, verify_files
from pantry.paths import resolve_recorded
from pantry.provenance import read_provenance
from pantry.train.checkpoint_info import read_checkpoint_info
from pantry.train.state import checkpoint_sha256

CURVE_COLUMNS = ("epoch", "split", "accuracy")
EVALUATION_COLUMNS = ("n_objects", "applicable", "accuracy")
EPISODE_COLUMNS = ("episode", "n_objects", "policy", "success", "steps", "expert_steps")
MODEL_ORDER = ("gnn", "mlp", "baseline")  # the paper's order: the GNN first


@dataclass
class Output:
    """One evaluation or rollout folder: its table's rows and its metrics.json (or {})."""

    path: Path
    rows: list[dict]
    summary: dict
    provenance: dict = field(default_factory=dict)  # provenance.json: who made it, from what

    @property
    def inputs(self) -> dict:
        """What the output was computed from (run, checkpoint hash); older outputs kept it in metrics.json."""
        return self.provenance.get("inputs") or self.summary


@dataclass
class Run:
    """One finished training run and what was measured on it."""

    path: Path
    name: str  # the folder relative to the sweep, '/'-separated
    config: dict  # the resolved TrainConfig the checkpoint holds
    final: dict  # metrics.json: numbers only
    curves: list[dict]  # metrics.parquet: one row per epoch and split
    provenance: dict  # provenance.json: command, overrides, experiment, git commit
    split_sizes: dict  # graphs per split, from the checkpoint
    evaluations: list[Output] = field(default_factory=list)
    rollouts: list[Output] = field(default_factory=list)
    variant: str = ""  # the settings that tell apart runs of one model in this sweep, e.g. "aggr=mean"
    data_changed: list[str] = field(default_factory=list)  # training datasets that hold other data now

    @property
    def base_model(self) -> str:
        """The model's name (gnn, mlp, ...), whatever its settings."""
        return str(self.config["model"]["name"])

    @property
    def model(self) -> str:
        """What the report groups by: the name, plus the variant where one model runs in several."""
        return f"{self.base_model} {self.variant}" if self.variant else self.base_model

    @property
    def seed(self) -> int:
        return int(self.config["seed"])


@dataclass
class Sweep:
    """Every run under `root`, the rollouts of no run, and the datasets the runs used."""

    root: Path
    runs: list[Run]
    rollouts: list[Output]  # rollout folders that belong to no run of the sweep (e.g. the expert's)
    unmatched: list[Path]  # evaluation folders whose run is not in the sweep
    datasets: dict[str, dict | None]  # dataset path as the runs name it -> info.json (None: unreadable)
    given: str = (
        ""  # the sweep folder as the user named it (REPORT.md prints no absolute path it was not given)
    )

    def relative(self, path: Path) -> str:
        return path.relative_to(self.root).as_posix() or "."


def collect_sweep(sweep: str | Path) -> Sweep:
    """Find every run folder under `sweep` (recursively) with its evaluations and rollouts."""
    root = Path(sweep)
    if not root.exists():
        raise PantryError(f"sweep {str(root)!r} does not exist")
    if not root.is_dir():
        raise PantryError(f"sweep {str(root)!r} is not a folder")
    root = root.resolve()
    outputs = _finished_outputs(root)
    run_dirs = sorted((d for d, stage in outputs.items() if stage == "train"), key=_natural)
    if not run_dirs:
        raise PantryError(
            f"sweep {str(root)!r} holds no runs (no finished `pantry train` output: "
            f"a folder whose {keys.MANIFEST_FILE} says train)"
        )
    runs = {d: _read_run(d, root) for d in run_dirs}
    _mark_changed_data(runs, root)
    owner = _Owner(root, runs)
    unmatched: list[Path] = []
    orphans: list[Output] = []
    for folder in sorted(outputs, key=_natural):
        if outputs[folder] == "evaluate":
            output = _read_output(folder / keys.EVALUATION_FILE, root, EVALUATION_COLUMNS, "evaluation")
            run = owner.of(output)
            if run is None:
                unmatched.append(output.path)
            else:
                run.evaluations.append(output)
        elif outputs[folder] == "rollout" and not _simulated(folder):  # those: the simulation section
            output = _read_output(folder / keys.EPISODES_FILE, root, EPISODE_COLUMNS, "rollout")
            run = owner.of(output)
            (orphans if run is None else run.rollouts).append(output)
    _label_variants(list(runs.values()))
    rank = {name: i for i, name in enumerate(ordered_models(r.model for r in runs.values()))}
    ordered = sorted(runs.values(), key=lambda r: (rank[r.model], r.seed, _natural(r.path)))
    return Sweep(root, ordered, orphans, unmatched, _datasets(ordered, root), str(sweep))


def _simulated(folder: Path) -> bool:
    """A rollout in the simulator (perception=camera or executor=arm): the report's sim section."""
    manifest = read_manifest(folder)
    config = (manifest.config if manifest else None) or {}
    return config.get("perception", "truth") != "truth" or config.get("executor", "teleport") != "teleport"


def _mark_changed_data(runs: dict[Path, Run], root: Path) -> None:
    """Note, per run, the training datasets whose fingerprint is not the one it recorded."""
    now: dict[str, str | None] = {}
    for folder, run in runs.items():
        manifest = read_manifest(folder)
        for entry in (manifest.extra.get("data") or []) if manifest else []:
            path = str(entry.get("path"))
            if path not in now:
                try:
                    now[path] = fingerprint(resolve_recorded(path, root))
                except PantryError:
                    now[path] = None  # gone or unreadable: the datasets table says so
            if now[path] is not None and now[path] != entry.get("fingerprint"):
                run.data_changed.append(path)


def _label_variants(runs: list[Run]) -> None:
    """Name the model settings (aggr, hidden, ...) that differ between runs of one model."""
    by_model: dict[str, list[Run]] = {}
    for run in runs:
        by_model.setdefault(run.base_model, []).append(run)
    for group in by_model.values():
        settings = [run.config["model"] for run in group]
        varying = sorted(k for k in settings[0] if len({repr(s.get(k)) for s in settings}) > 1)
        for run in group:
            run.variant = " ".join(f"{k}={run.config['model'].get(k)}" for k in varying)


def base_name(model: str) -> str:
    """`gnn` of a variant label such as `gnn aggr=mean`."""
    return model.split(" ", 1)[0]


def ordered_models(names: Iterable[str]) -> list[str]:
    """Model names in the paper's order (variants beside their model), unknown ones after."""
    names = set(names)
    rank = {m: i for i, m in enumerate(MODEL_ORDER)}
    return sorted(names, key=lambda m: (rank.get(base_name(m), len(rank)), base_name(m), m))


def _natural(path: Path) -> list:
    """Sort key that puts gnn_s2 before gnn_s10."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.as_posix())]


def _visible(path: Path, root: Path) -> bool:
    # Hidden folders hold unfinished outputs (`.name.pantry-staging`) or swapped-out old ones;
    # a reproduce sweep's learning-curve runs and unseen-world outputs are reported by their own
    # tables, not as runs.
    parts = path.relative_to(root).parts
    return not any(part.startswith(".") for part in parts) and parts[:1] not in (
        (keys.CURVE_DIR,),
        (keys.WORLDS_DIR,),
    )


def _finished_outputs(root: Path) -> dict[Path, str]:
    """folder -> stage of every finished pantry output under `root` (their manifests).

    Output-looking files outside any finished output (a run folder without a manifest:
    written by an older pantry, or by hand) stop the report rather than being guessed at.
    """
    found: dict[Path, str] = {}
    for path in root.rglob(keys.MANIFEST_FILE):
        if not _visible(path.parent, root):
            continue
        manifest = read_manifest(path.parent)
        if manifest is not None:
            # every file as pantry wrote it: a flipped, truncated or replaced checkpoint or
            # rollouts.mcap is refused here, in one line, before anything is read from it
            kind = "run" if manifest.stage == "train" else manifest.stage
            verify_files(
                path.parent, manifest, what=f"corrupt {kind} {path.parent.relative_to(root).as_posix()!r}"
            )
            found[path.parent] = manifest.stage
    # A two-rename swap cut between its renames: the whole side stands in for the missing folder.
    for old in root.rglob(f".*{OLD_TAG}"):
        target = old.with_name(old.name[1 : -len(OLD_TAG)])
        if _visible(old.parent, root) and not target.exists():
            where = locate(target)
            manifest = read_manifest(where)
            if manifest is not None:
                found[where] = manifest.stage
    for name in (keys.CHECKPOINT_FILE, keys.EVALUATION_FILE, keys.EPISODES_FILE):
        for path in root.rglob(name):
            if _visible(path.parent, root) and path.parent not in found:
                raise PantryError(
                    f"{path.parent.relative_to(root).as_posix() or '.'!r} under the sweep holds "
                    f"{name} but no {keys.MANIFEST_FILE}: not a finished pantry output (written by an "
                    "older pantry, or by hand); rerun its stage or move it out of the sweep"
                )
    return found


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def _read_table(path: Path, required: tuple[str, ...], what: str) -> list[dict]:
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as err:
        raise PantryError(f"{what}: cannot read {path.name}: {_first_line(err)}") from None
    missing = [c for c in required if c not in table.column_names]
    if missing:
        raise PantryError(f"{what}: {path.name} lacks column(s) {', '.join(missing)}")
    return table.to_pylist()


def _read_json(path: Path, what: str) -> dict:
    try:
        value = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise PantryError(f"{what}: cannot read {path.name}: {_first_line(err)}") from None
    if not isinstance(value, dict):
        raise PantryError(f"{what}: {path.name} is not a JSON object")
    return value


def _read_run(folder: Path, root: Path) -> Run:
    name = folder.relative_to(root).as_posix() or "."
    what = f"corrupt run {name!r}"
    final = _read_json(folder / keys.METRICS_JSON, what)
    parquet = folder / keys.METRICS_PARQUET
    if not parquet.is_file():
        raise PantryError(f"{what}: it has no {keys.METRICS_PARQUET}")
    curves = _read_table(parquet, CURVE_COLUMNS, what)
    try:
        payload = read_checkpoint_info(folder / keys.CHECKPOINT_FILE)  # no torch: config and sizes only
    except Exception:  # one message for every way a checkpoint can be unreadable
        raise PantryError(f"{what}: {keys.CHECKPOINT_FILE} is not a readable pantry checkpoint") from None
    config = payload.get("config")
    if not isinstance(config, dict) or not isinstance(config.get("model"), dict) or "seed" not in config:
        raise PantryError(f"{what}: {keys.CHECKPOINT_FILE} holds no training config")
    sizes = payload.get("split_sizes") if isinstance(payload.get("split_sizes"), dict) else {}
    return Run(folder, name, config, final, curves, read_provenance(folder), sizes)


def _read_output(table: Path, root: Path, required: tuple[str, ...], kind: str) -> Output:
    folder = table.parent
    what = f"corrupt {kind} {folder.relative_to(root).as_posix()!r}"
    rows = _read_table(table, required, what)
    summary_path = folder / keys.METRICS_JSON
    summary = _read_json(summary_path, what) if summary_path.is_file() else {}
    return Output(folder, rows, summary, read_provenance(folder))


class _Owner:
    """Which run an evaluation or rollout folder belongs to."""

    def __init__(self, root: Path, runs: dict[Path, Run]) -> None:
        self.root, self.runs = root, runs
        self._by_hash: dict[str, Run] | None = None

    def of(self, output: Output) -> Run | None:
        for folder in (output.path, *output.path.parents):
            if folder in self.runs:
                return self.runs[folder]
            if folder == self.root:
                break
        sha = output.inputs.get("checkpoint_sha256")
        if isinstance(sha, str) and sha in self.by_hash():
            return self.by_hash()[sha]
        run = output.inputs.get("run")
        if isinstance(run, str):
            return self.runs.get(resolve_recorded(run, self.root).resolve())
        return None

    def by_hash(self) -> dict[str, Run]:
        if self._by_hash is None:  # hashing every checkpoint only when an output lies outside its run
            self._by_hash = {checkpoint_sha256(d): r for d, r in self.runs.items()}
        return self._by_hash


def _datasets(runs: list[Run], root: Path) -> dict[str, dict | None]:
    """info.json of every training and evaluation dataset the runs name, in first-use order."""
    paths: list[str] = []
    for run in runs:
        data = run.config.get("data", [])
        paths += [data] if isinstance(data, str) else [str(d) for d in data]
        paths += [str(r["dataset"]) for e in run.evaluations for r in e.rows if r.get("dataset")]
    infos: dict[str, dict | None] = {}
    for path in dict.fromkeys(paths):
        try:
            infos[path] = read_info(resolve_recorded(path, root))
        except PantryError:
            infos[path] = None  # moved or deleted since: the report says so instead of failing
    return infos
