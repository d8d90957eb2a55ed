"""Output ownership and whole-output commits (pantry/outputs.py), for every stage.

Kills are injected in-process at each named point of the swap (`outputs.kill_hook`
raising an exception that nothing in pantry catches), with the atomic exchange and
with the two-rename fallback; after each, the stage's own reader must see either
the old output or the new one, whole, and the next run must finish cleanly.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import shutil
from collections.abc import Callable
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml

from pantry import keys, outputs
from pantry.cli.app import compose_config, to_schema
from pantry.dataset import read_info, read_tables, write_dataset
from pantry.dataset.generate import ensure_dataset
from pantry.errors import PantryError
from pantry.evaluate.zero_shot import evaluate_run
from pantry.report import write_report
from pantry.rollout.runner import rollout
from pantry.rollout.trained_run import load_run
from pantry.train.loop import train
from tests.conftest import generate_config


class Killed(BaseException):
    """Stands in for SIGKILL: not an Exception, so no `except Exception` cleanup runs."""


def config(stage: str, *overrides: str):
    return to_schema(compose_config(stage, [*overrides]))


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("outputs")
    write_dataset(root / "data", generate_config("n_graphs=60", "seed=3"))
    train(config("train", f"data={root / 'data'}", f"out={root / 'run'}", "epochs=1", "progress=false"))
    return root


# stage -> (write the output at `out` with variant v, read it back as the stage's reader does)
def _generate(base: Path, out: Path, v: int) -> None:
    ensure_dataset(
        generate_config("n_graphs=8", f"seed={10 + v}", f"out={out}", "overwrite=true", "progress=false")
    )


def _read_generate(base: Path, out: Path) -> int:
    info = read_info(out)
    nodes, graphs, _ = read_tables(out)
    assert graphs.num_rows == 8 and info["counts"]["graphs"] == 8
    return info["seed"] - 10


def _train(base: Path, out: Path, v: int) -> None:
    train(config("train", f"data={base / 'data'}", f"out={out}", "epochs=1", f"seed={v}", "overwrite=true",
                 "progress=false"))  # fmt: skip


def _read_train(base: Path, out: Path) -> int:
    run = load_run(out)  # the rollout's reader: manifest, checkpoint
    where, _ = outputs.read_output(out, "train")
    # metrics.json holds numbers only; the run's seed is in its config
    seed = yaml.safe_load((where / keys.CONFIG_YAML).read_text())["seed"]
    assert run.path == where and (where / keys.CONFIG_YAML).read_text().count(f"seed: {seed}\n") == 1
    rows = pq.read_table(where / keys.METRICS_PARQUET).num_rows
    # epochs 0 and 1 for each split the run has (a tiny episode split may leave val empty):
    # the metrics of this very run, not rows left from the run it replaced
    splits = set(pq.read_table(where / keys.SPLIT_FILE).column(keys.SPLIT).to_pylist())
    assert rows == 2 * len(splits)
    return seed


def _evaluate(base: Path, out: Path, v: int) -> None:
    evaluate_run(
        config(
            "evaluate", f"run={base / 'run'}", "n_objects=[2]", "n_graphs=6", f"seed={1000 + v}",
            f"data_root={base / 'eval_data'}", f"out={out}", "overwrite=true", "progress=false",
        )
    )  # fmt: skip


def _read_evaluate(base: Path, out: Path) -> int:
    where, _ = outputs.read_output(out, "evaluate")
    summary = json.loads((where / keys.PROVENANCE_FILE).read_text())["inputs"]  # metrics.json: numbers
    rows = pq.read_table(where / keys.EVALUATION_FILE).to_pylist()
    assert [r["dataset"] for r in rows] == summary["datasets"]
    return summary["evaluation_seed"] - 1000


def _rollout(base: Path, out: Path, v: int) -> None:
    rollout(
        config(
            "rollout", "policy=expert", "n_objects=3", "episodes=2", f"seed={2000 + v}", f"out={out}",
            "overwrite=true", "progress=false",
        )
    )  # fmt: skip


def _read_rollout(base: Path, out: Path) -> int:
    from pantry.rollout.logs.rollout_log import read_rollout_log

    where, _ = outputs.read_output(out, "rollout")
    summary = json.loads((where / keys.PROVENANCE_FILE).read_text())["inputs"]  # metrics.json: numbers
    log = read_rollout_log(where / keys.ROLLOUT_MCAP)
    assert log.provenance["seed"] == str(summary["seed"]) and len(list(log.episodes)) == 2
    assert pq.read_table(where / keys.EPISODES_FILE).num_rows == 2
    return summary["seed"] - 2000


def _report(base: Path, out: Path, v: int) -> None:
    sweep = base / f"sweep{v}"
    if not sweep.exists():
        for i in range(v + 1):  # sweep v holds v + 1 copies of the run
            shutil.copytree(base / "run", sweep / f"r{i}")
    write_report(sweep, out, overwrite=True)


def _read_report(base: Path, out: Path) -> int:
    where, manifest = outputs.read_output(out, "report")
    rows = pq.read_table(where / keys.RESULTS_FILE).num_rows  # one row per run: sweep v has v + 1
    assert manifest.config["sweep"].endswith(f"sweep{rows - 1}") and (where / keys.REPORT_FILE).is_file()
    return rows - 1


STAGES: dict[str, tuple[Callable, Callable]] = {
    "generate": (_generate, _read_generate),
    "train": (_train, _read_train),
    "evaluate": (_evaluate, _read_evaluate),
    "rollout": (_rollout, _read_rollout),
    "report": (_report, _read_report),
}
POINTS = [
    (True, "staged"),
    (True, "exchanged"),
    (False, "staged"),
    (False, "moved_aside"),
    (False, "moved_in"),
]


@pytest.mark.parametrize("stage", list(STAGES))
def test_a_kill_at_every_rename_point_leaves_the_old_or_the_new_output_whole(
    stage: str, base: Path, tmp_path, monkeypatch
) -> None:
    make, read = STAGES[stage]
    out = tmp_path / "out"
    make(base, out, 0)
    assert read(base, out) == 0
    seen = []
    for exchange, point in POINTS:
        before = read(base, out)
        monkeypatch.setattr(outputs, "use_exchange", exchange)

        def kill(at: str, point: str = point) -> None:
            if at == point:
                raise Killed(at)

        monkeypatch.setattr(outputs, "kill_hook", kill)
        with pytest.raises(Killed):
            make(base, out, 1 - before)
        monkeypatch.setattr(outputs, "kill_hook", None)
        after = read(base, out)  # whole: the reader's own consistency checks passed
        assert after in (before, 1 - before)
        seen.append(after != before)
        make(base, out, 1 - after)  # the next run settles what the kill left
        assert read(base, out) == 1 - after
        assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]
    # a kill before any rename keeps the old output; after the swap the new one is there
    assert seen == [False, True, False, True, True]


def _snapshot(folder: Path) -> dict[str, tuple[bytes, int]]:
    return {
        p.relative_to(folder).as_posix(): (p.read_bytes(), p.stat().st_mtime_ns)
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def _users_folder(path: Path) -> Path:
    path.mkdir()
    (path / "thesis.tex").write_text("\\chapter{years of work}\n")
    (path / ".bashrc").write_text("alias ll='ls -l'\n")
    (path / "info.json").write_text('{"schema_version": 1, "mine": true}\n')
    (path / "config.yaml").write_text("not: pantry\n")
    (path / "metrics.json").write_text('{"epochs": 3}\n')
    (path / "projects").mkdir()
    (path / "projects" / "code.py").write_text("print('hi')\n")
    return path


@pytest.mark.parametrize("stage", list(STAGES))
@pytest.mark.parametrize("overwrite", [False, True])
def test_a_folder_of_user_files_is_refused_and_untouched(
    stage: str, overwrite: bool, base: Path, tmp_path
) -> None:
    make, _ = STAGES[stage]
    out = _users_folder(tmp_path / "home")
    before = _snapshot(out)
    with pytest.raises(PantryError, match="did not write") as err:
        if overwrite:
            make(base, out, 0)  # every helper passes overwrite=true
        else:
            {"generate": lambda: ensure_dataset(generate_config("n_graphs=8", f"out={out}", "progress=false")),
             "train": lambda: train(config("train", f"data={base / 'data'}", f"out={out}", "epochs=1",
                                           "progress=false")),
             "evaluate": lambda: evaluate_run(config("evaluate", f"run={base / 'run'}", "n_objects=[2]",
                                                     f"out={out}", "progress=false")),
             "rollout": lambda: rollout(config("rollout", "episodes=1", f"out={out}", "progress=false")),
             "report": lambda: write_report(base, out)}[stage]()  # fmt: skip
    assert "\n" not in str(err.value)
    assert _snapshot(out) == before
    assert [p.name for p in tmp_path.iterdir()] == ["home"]  # no staging folder left beside it


def test_a_user_file_inside_an_output_blocks_its_replacement(base: Path, tmp_path) -> None:
    out = tmp_path / "ds"
    _generate(base, out, 0)
    (out / "notes.txt").write_text("mine\n")
    before = _snapshot(out)
    with pytest.raises(PantryError, match=r"manifest does not list \(notes.txt\)"):
        _generate(base, out, 1)
    assert _snapshot(out) == before


def test_another_stages_output_is_refused(base: Path, tmp_path) -> None:
    with pytest.raises(PantryError, match="holds a pantry train output, not a evaluate output"):
        evaluate_run(config("evaluate", f"run={base / 'run'}", "n_objects=[2]", f"out={base / 'run'}"))
    with pytest.raises(PantryError, match="is a pantry generate output, not a train output"):
        load_run(base / "data")


def test_a_new_run_takes_its_old_runs_derived_files_with_it(base: Path, tmp_path) -> None:
    run = tmp_path / "run"
    _train(base, run, 0)
    _evaluate(base, run / "eval", 0)
    _rollout(base, run / "rollout", 0)
    assert (run / "eval" / keys.METRICS_JSON).is_file()
    _train(base, run, 1)
    assert sorted(p.name for p in run.iterdir()) == sorted(
        [
            keys.MANIFEST_FILE,
            keys.CHECKPOINT_FILE,
            keys.METRICS_JSON,
            keys.METRICS_PARQUET,
            keys.CONFIG_YAML,
            keys.SPLIT_FILE,
            keys.PROVENANCE_FILE,
            keys.EPOCH_CURVE_CSV,
        ]  # fmt: skip
    )


def test_empty_paths_are_one_line_errors() -> None:
    for call in (
        lambda: outputs.check_out("", "generate"),
        lambda: outputs.read_output("", "train", what="run"),
    ):
        with pytest.raises(PantryError, match="must name a folder, got an empty path"):
            call()


def test_a_live_writer_is_not_disturbed(base: Path, tmp_path) -> None:
    out = tmp_path / "ds"
    staging = outputs.staging_path(out)
    staging.mkdir()
    (staging / outputs.OWNER_FILE).write_text("4242\n")
    with open(staging / outputs.OWNER_FILE) as held:  # a writer holds this lock while it writes
        fcntl.flock(held.fileno(), fcntl.LOCK_EX)
        with pytest.raises(PantryError, match=r"another pantry process \(pid 4242\)"):
            _generate(base, out, 0)
    assert (staging / outputs.OWNER_FILE).is_file()


def test_a_recorded_pid_that_is_alive_but_holds_no_lock_is_a_dead_writer(base: Path, tmp_path) -> None:
    # pids are reused: pid 1 is always alive, yet it is not the writer that left this folder
    out = tmp_path / "ds"
    staging = outputs.staging_path(out)
    staging.mkdir()
    (staging / outputs.OWNER_FILE).write_text("1\n")
    _generate(base, out, 0)
    assert not staging.exists() and outputs.read_output(out, "generate")[1].stage == "generate"


# --- the edges (issue 22): files that look like pantry's, paths no output can take --------


@pytest.mark.parametrize("names", [["a.partial-1", "notes.txt"], ["x.pantry-old"], ["y.pantry-staging"]])
def test_user_files_named_like_temporaries_alone_in_a_folder_are_refused(base, tmp_path, names) -> None:
    out = tmp_path / "home"
    out.mkdir()
    for name in names:
        (out / name).write_text("mine\n")
    before = _snapshot(out)
    with pytest.raises(PantryError, match="did not write"):
        _generate(base, out, 0)
    assert _snapshot(out) == before


def test_user_files_named_like_temporaries_inside_an_output_block_its_replacement(base, tmp_path) -> None:
    out = tmp_path / "ds"
    _generate(base, out, 0)
    (out / "draft.partial-3").write_text("mine\n")  # not hidden: not pantry's `.<name>.partial-<pid>`
    (out / keys.DATA_DIR / "keep.pantry-old").write_text("mine\n")
    before = _snapshot(out)
    with pytest.raises(PantryError, match="manifest does not list"):
        _generate(base, out, 1)
    assert _snapshot(out) == before


@pytest.mark.parametrize("info_name", ["info.json", keys.INFO_FILE])
def test_an_info_json_naming_the_users_files_is_not_a_dataset(base, tmp_path, info_name) -> None:
    out = tmp_path / "home"
    (out / keys.META_DIR).mkdir(parents=True)
    (out / "thesis.tex").write_text("years of work\n")
    digest = hashlib.sha256(b"years of work\n").hexdigest()
    (out / info_name).write_text(json.dumps({"schema_version": 2, "sha256": {"thesis.tex": digest}}))
    before = _snapshot(out)
    with pytest.raises(PantryError, match="did not write"):
        _generate(base, out, 0)
    assert _snapshot(out) == before


@pytest.mark.parametrize(
    ("out", "message"),
    [(".", "not a folder of its own"), ("/", "not a folder of its own"), ("..", "not a folder of its own"),
     ("x" * 300, "a name of 300 bytes; at most 239 fit")],
)  # fmt: skip
def test_paths_no_output_can_take_are_one_line_errors(base, out, message) -> None:
    with pytest.raises(PantryError, match=message) as err:
        _generate(base, Path(out), 0)
    assert "\n" not in str(err.value)


def test_a_symlink_out_is_refused_and_neither_link_nor_target_changes(base, tmp_path) -> None:
    target, link = tmp_path / "target", tmp_path / "link"
    _generate(base, target, 0)
    link.symlink_to(target)
    before = _snapshot(target)
    with pytest.raises(PantryError, match="is a symlink"):
        _generate(base, link, 1)
    assert link.is_symlink() and link.readlink() == target and _snapshot(target) == before


def test_a_kill_at_the_first_rename_then_an_up_to_date_rerun_leaves_out_whole(
    base, tmp_path, monkeypatch
) -> None:
    out = tmp_path / "ds"
    _generate(base, out, 0)
    monkeypatch.setattr(outputs, "use_exchange", False)

    def kill(point: str) -> None:
        if point == "moved_aside":
            raise Killed(point)

    monkeypatch.setattr(outputs, "kill_hook", kill)
    with pytest.raises(Killed):
        _generate(base, out, 1)
    monkeypatch.setattr(outputs, "kill_hook", None)
    assert not out.exists()  # the window: OUT moved aside, the new output staged
    # the rerun asks for the output that was being written, finds it up to date, and still settles
    cfg = generate_config("n_graphs=8", "seed=11", f"out={out}", "progress=false")
    _, created = ensure_dataset(cfg)
    assert not created and read_info(out)["seed"] == 11
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


def test_an_up_to_date_rerun_tidies_what_a_kill_left(base, tmp_path) -> None:
    out = tmp_path / "ds"
    _generate(base, out, 0)
    shutil.copytree(out, outputs.staging_path(out))  # a finished staging never swapped in
    shutil.copytree(out, tmp_path / f".{out.name}{outputs.OLD_TAG}")  # an old side never removed
    _, created = ensure_dataset(generate_config("n_graphs=8", "seed=10", f"out={out}", "progress=false"))
    assert not created and sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


def test_manifest_digests_name_every_file_and_catch_a_change(base, tmp_path) -> None:
    out = tmp_path / "ds"
    _generate(base, out, 0)
    manifest = outputs.read_manifest(out)
    assert sorted(manifest.sha256) == manifest.files
    for name in manifest.files:  # against hashlib directly
        assert manifest.sha256[name] == hashlib.sha256((out / name).read_bytes()).hexdigest()
    outputs.verify_files(out, manifest)
    (out / keys.CARD_FILE).write_text("edited\n")
    with pytest.raises(
        PantryError, match="README.md does not match the sha256 its .pantry-output.json records"
    ):
        outputs.verify_files(out, manifest)
