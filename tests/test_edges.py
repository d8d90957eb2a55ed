"""Issue 22's guards that are not about one stage's files: config keys, science, bad values."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from pantry import keys
from pantry.cli.app import compose_config, to_schema
from pantry.dataset import write_dataset
from pantry.errors import PantryError
from pantry.report import write_report
from pantry.reproduce.protocol import train_configs
from pantry.rollout.runner import rollout
from pantry.rollout.trained_run import load_run
from pantry.train.checkpoint import load_checkpoint, model_from_checkpoint, save_checkpoint
from pantry.train.checkpoint_info import read_checkpoint_info
from pantry.train.loop import train
from tests.conftest import generate_config


def test_reproduce_has_the_overwrite_key_and_hands_it_to_every_run() -> None:
    for value in (False, True):
        cfg = to_schema(compose_config("reproduce", ["profile=smoke", f"overwrite={str(value).lower()}"]))
        assert cfg.overwrite is value
        runs = train_configs(cfg, ["datasets/x"])
        assert runs and all(run.overwrite is value for run in runs)


# --- everything read is verified: checkpoints and a sweep's files --------------------------


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    """A sweep of one trained run and one expert rollout (what `pantry report` reads)."""
    root = tmp_path_factory.mktemp("edges")
    write_dataset(root / "data", generate_config("n_graphs=30", "seed=3"))
    train(
        config(
            "train", f"data={root / 'data'}", f"out={root / 'sweep' / 'run'}", "epochs=1", "progress=false"
        )
    )
    rollout(
        config("rollout", "n_objects=3", "episodes=2", f"out={root / 'sweep' / 'roll'}", "progress=false")
    )
    return root / "sweep"


def config(stage: str, *overrides: str):
    return to_schema(compose_config(stage, list(overrides)))


def _flip_share(path: Path, share: float) -> None:
    data = bytearray(path.read_bytes())
    rng = np.random.default_rng(0)
    for i in rng.choice(len(data), size=max(1, int(len(data) * share)), replace=False):
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("share", [0.01, 0.5])
def test_a_checkpoint_with_flipped_bytes_is_refused_by_every_reader(sweep, tmp_path, share) -> None:
    run = tmp_path / "sweep" / "run"
    shutil.copytree(sweep / "run", run)
    _flip_share(run / keys.CHECKPOINT_FILE, share)
    readers = {
        "evaluate, train": lambda: load_checkpoint(run),
        "rollout": lambda: load_run(run),
        "report": lambda: read_checkpoint_info(run),
        "report of the sweep": lambda: write_report(run.parent, tmp_path / "report"),
    }
    for name, read in readers.items():
        with pytest.raises(PantryError, match="does not match the sha256") as err:
            read()
        assert "\n" not in str(err.value), name
    assert not (tmp_path / "report").exists()


def _payload(sweep: Path) -> dict:
    payload = load_checkpoint(sweep / "run")
    return {**payload, "model": {k: v.clone() for k, v in payload["model"].items()}}


@pytest.mark.parametrize("count", ["one", "half", "all"])
def test_weights_with_any_nan_are_refused(sweep, count) -> None:
    payload = _payload(sweep)
    name, weights = next(
        (k, v) for k, v in payload["model"].items() if v.is_floating_point() and v.numel() > 2
    )
    flat = weights.view(-1)
    flat[{"one": slice(1, 2), "half": slice(0, flat.numel() // 2), "all": slice(None)}[count]] = float("nan")
    assert (
        int(torch.isnan(weights).sum()) == {"one": 1, "half": flat.numel() // 2, "all": flat.numel()}[count]
    )
    with pytest.raises(PantryError, match=f"checkpoint weights {name!r} are not finite"):
        model_from_checkpoint(payload)


def test_a_hand_rewritten_checkpoint_is_refused_by_its_digest(sweep, tmp_path) -> None:
    # NaN weights, another shape, an unknown model: each saved properly, yet not what the run wrote
    edits = [
        lambda p: next(iter(p["model"].values())).view(-1).__setitem__(0, float("nan")),
        lambda p: p["model"].update({next(iter(p["model"])): torch.zeros(2, 2)}),
        lambda p: p["config"]["model"].update(name="transformer"),
    ]
    for i, edit in enumerate(edits):
        run = tmp_path / f"s{i}" / "run"
        shutil.copytree(sweep / "run", run)
        payload = _payload(sweep)
        payload["config"] = json.loads(json.dumps(payload["config"]))
        edit(payload)
        save_checkpoint(run / keys.CHECKPOINT_FILE, {k: v for k, v in payload.items() if k != "format"})
        for read in (load_checkpoint, read_checkpoint_info):
            with pytest.raises(PantryError, match="does not match the sha256"):
                read(run)
        with pytest.raises(PantryError, match="does not match the sha256"):
            write_report(run.parent, tmp_path / f"report{i}")


@pytest.mark.parametrize("spoil", ["empty", "random", "truncated"])
def test_the_report_refuses_a_spoiled_rollouts_mcap(sweep, tmp_path, spoil) -> None:
    copy = tmp_path / "sweep"
    shutil.copytree(sweep, copy)
    mcap = copy / "roll" / keys.ROLLOUT_MCAP
    data = mcap.read_bytes()
    mcap.write_bytes(
        {
            "empty": b"",
            "random": np.random.default_rng(1).bytes(len(data)),
            "truncated": data[: len(data) // 2],
        }[spoil]
    )
    with pytest.raises(PantryError, match="rollouts.mcap does not match the sha256") as err:
        write_report(copy, tmp_path / "report")
    assert "\n" not in str(err.value) and not (tmp_path / "report").exists()


def test_the_untouched_sweep_reports(sweep, tmp_path) -> None:
    write_report(sweep, tmp_path / "report")  # the refusals above are about the spoils, not the sweep
    assert (tmp_path / "report" / keys.REPORT_FILE).is_file()


def test_a_changed_split_file_is_refused(sweep, tmp_path) -> None:
    from pantry.train.split import read_split

    run = tmp_path / "run"
    shutil.copytree(sweep / "run", run)
    assert len(read_split(run, "test")) == 1
    _flip_share(run / keys.SPLIT_FILE, 0.01)
    with pytest.raises(PantryError, match="split.parquet does not match the sha256"):
        read_split(run, "test")


# --- config keys Hydra takes and pantry would ignore -----------------------------------------


@pytest.mark.parametrize(
    ("stage", "override", "named"),
    [("generate", "+foo=1", "'foo'"), ("train", "+foo=1", "'foo'"), ("generate", "+world.bar=2", "'world.bar'"),
     ("rollout", "+expert.nope=true", "'expert.nope'"), ("evaluate", "+sim.x=1", "'sim'")],
)  # fmt: skip
def test_an_unknown_key_is_refused_naming_it(stage, override, named) -> None:
    from pantry.cli.app import compose_config

    with pytest.raises(PantryError, match=f"unknown key {named}") as err:
        to_schema(compose_config(stage, [override]))
    assert "\n" not in str(err.value)


def test_an_empty_mapping_override_is_refused() -> None:
    with pytest.raises(PantryError, match=r"world.objects=\{\} changes nothing"):
        compose_config("generate", ["world.objects={}"])


def test_every_stage_and_profile_composes_without_unknown_keys() -> None:
    # the shipped configs themselves hold only keys their schemas take
    for stage, overrides in [("generate", []), ("train", []), ("evaluate", []), ("rollout", []), ("report", []),
                             ("merge", []), ("reproduce", ["profile=paper"]), ("reproduce", ["profile=smoke"]),
                             ("reproduce", ["profile=beyond"]), ("reproduce", ["profile=sim"]),
                             ("train", ["experiment=paper_fig5"]), ("train", ["experiment=paper_fig6"]),
                             ("train", ["experiment=beyond_mixed"]), ("train", ["experiment=beyond_models"])]:  # fmt: skip
        to_schema(compose_config(stage, overrides))


# --- every bad input one line ----------------------------------------------------------------


@pytest.mark.parametrize(
    ("stage", "overrides", "message"),
    [("train", ["data=[d,./d]"], "data names './d' twice"),
     ("train", ["lr=1e300"], r"lr must be in \(0, 10\]"),
     ("train", ["threads=100000"], r"threads must be in 1\.\.256"),
     ("evaluate", ["threads=100000"], r"threads must be in 1\.\.256"),
     ("rollout", ["threads=100000"], r"threads must be in 1\.\.256")],
)  # fmt: skip
def test_bad_values_are_refused_before_any_work(stage, overrides, message) -> None:
    with pytest.raises(PantryError, match=message):
        to_schema(compose_config(stage, overrides))


def test_log_start_beyond_what_mcap_times_hold_is_refused() -> None:
    from pantry.rollout.logs.rollout_log import LOG_START_MAX, resolve_log_start

    assert LOG_START_MAX < 2**64 // 2  # room for the steps' offsets in a uint64
    assert resolve_log_start(str(LOG_START_MAX)) == LOG_START_MAX
    assert resolve_log_start("2026-01-01T00:00:00+00:00") == 1767225600 * 10**9  # date -d ... +%s
    for value in ("99999999999999999999999", str(LOG_START_MAX + 1), "9999-01-01", "1960-01-01"):
        with pytest.raises(PantryError, match="log_start must lie between 1970 and 2116"):
            resolve_log_start(value)


def _cli(argv: list[str]) -> tuple[int, list[str]]:
    import contextlib
    import io

    from pantry.cli.main import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv)
    return rc, [line for line in err.getvalue().splitlines() if line.strip()]


def test_replay_connect_to_garbage_is_one_line(sweep) -> None:
    rc, lines = _cli(["replay", str(sweep / "roll" / keys.ROLLOUT_MCAP), "--connect", "garbage://x"])
    assert rc != 0 and len(lines) == 1 and "--connect 'garbage://x'" in lines[0]


def test_a_full_disk_is_one_line_and_the_old_output_stays_whole(tmp_path) -> None:
    import resource
    import subprocess
    import sys

    out = tmp_path / "ds"
    write_dataset(out, generate_config("n_graphs=8", "seed=1", f"out={out}"))
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (20 * 1024, 20 * 1024))  # ulimit -f 20

    argv = ["generate", "n_graphs=400", "seed=2", "overwrite=true", f"out={out}", "progress=false"]
    code = "import sys; from pantry.cli.main import main; sys.exit(main(sys.argv[1:]))"
    done = subprocess.run(
        [sys.executable, "-c", code, *argv], capture_output=True, text=True, preexec_fn=limit
    )
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert done.returncode != 0 and len(lines) == 1 and "File too large" in lines[0], done.stderr
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


# --- guards on the science -------------------------------------------------------------------


def test_evaluating_a_run_on_its_own_training_data_is_refused(sweep, tmp_path) -> None:
    from pantry.evaluate.zero_shot import evaluate_run

    data = sweep.parent / "data"
    copy = tmp_path / "copy"  # the same data under another name is the same data
    shutil.copytree(data, copy)
    for given in (data, copy):
        with pytest.raises(PantryError, match="own training data"):
            evaluate_run(
                config("evaluate", f"run={sweep / 'run'}", f"data=[{given}]", f"out={tmp_path / 'ev'}")
            )
    assert not (tmp_path / "ev").exists()
    # its held-out states are what split=test scores
    rows = evaluate_run(config("evaluate", f"run={sweep / 'run'}", "split=test", f"out={tmp_path / 'ev'}"))
    assert rows and all(row["n_graphs"] > 0 for row in rows)


def test_a_run_trained_with_a_relative_path_evaluates_from_another_folder(tmp_path, monkeypatch) -> None:
    from pantry.evaluate.zero_shot import evaluate_run

    (tmp_path / "project").mkdir()
    monkeypatch.chdir(tmp_path / "project")
    write_dataset(tmp_path / "project" / "d", generate_config("n_graphs=30", "seed=3"))
    run = tmp_path / "runs" / "run"  # not below the folder `d` is relative to
    train(config("train", "data=d", f"out={run}", "epochs=1", "progress=false"))
    far = tmp_path / "far"
    far.mkdir()
    monkeypatch.chdir(far)  # `d` means nothing here, nor below any ancestor of the run
    rows = evaluate_run(config("evaluate", f"run={run}", "n_objects=[2]", "n_graphs=5",
                               f"data_root={tmp_path / 'eval'}", f"out={tmp_path / 'ev'}", "progress=false"))  # fmt: skip
    assert [row["n_objects"] for row in rows] == [2]


# --- planted bugs the suite must catch -------------------------------------------------------


def test_the_steps_ratio_counts_solved_episodes_only() -> None:
    from pantry.rollout.outputs import headline_rates

    # hand-derived: the solved episodes took 4/4 and 6/3 of the expert's steps; the failed
    # one's 20 steps (4x the expert) say nothing about efficiency and must not count
    rates = headline_rates([True, False, True], [4, 20, 6], [4, 5, 3], [0, 1, 0])
    assert rates["mean_steps_ratio"] == pytest.approx(1.5)  # (1 + 2) / 2, not (1 + 4 + 2) / 3
    assert rates["success_rate"] == pytest.approx(2 / 3)
    assert rates["illegal_move_rate"] == pytest.approx(1 / 30)
    assert headline_rates([False], [9], [3], [0])["mean_steps_ratio"] is None


def _output(folder: Path, stage: str, files: dict[str, str]) -> None:
    from pantry import outputs

    folder.mkdir(parents=True)
    for name, text in files.items():
        (folder / name).write_text(text)
    (folder / keys.MANIFEST_FILE).write_text(outputs.Manifest(stage, sorted(files)).to_json())


@pytest.mark.parametrize(
    ("outer", "inner", "owned"),
    # DESIGN.md: a run holds its evaluations and rollouts; a reproduce folder holds every stage;
    # nothing else nests
    [("train", "evaluate", True), ("train", "rollout", True), ("train", "generate", False),
     ("train", "train", False), ("train", "report", False), ("generate", "generate", False),
     ("evaluate", "evaluate", False), ("reproduce", "generate", True), ("reproduce", "train", True)],
)  # fmt: skip
def test_only_the_outputs_a_stage_may_hold_count_as_its_own(tmp_path, outer, inner, owned) -> None:
    from pantry import outputs

    _output(tmp_path / "out", outer, {"a.txt": "a"})
    _output(tmp_path / "out" / "nested", inner, {"b.txt": "b"})
    foreign = outputs.foreign_files(tmp_path / "out", outputs.read_manifest(tmp_path / "out"))
    assert foreign == ([] if owned else [f"nested/ (a pantry {inner} output)"])
    (tmp_path / "out" / "nested" / "mine.txt").write_text("x")  # a stray file inside an owned one
    foreign = outputs.foreign_files(tmp_path / "out", outputs.read_manifest(tmp_path / "out"))
    assert foreign == (["nested/mine.txt"] if owned else [f"nested/ (a pantry {inner} output)"])
