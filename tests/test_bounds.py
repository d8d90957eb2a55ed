"""Every config value is checked before any work, with upper bounds named; strict JSON; MCAP damage."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pantry import outputs
from pantry.cli.app import compose_config, to_schema
from pantry.errors import PantryError
from pantry.rollout.logs.rollout_log import read_rollout_log


@pytest.mark.parametrize(
    "stage, override, message",
    [
        ("generate", "n_graphs=1000000000000", "more than the limit of 50000000"),
        ("generate", "expert.grid_step=1e-9", "more than the limit of 4000000"),
        ("generate", "world.width=inf", "world.width must be a finite number"),
        ("generate", "world.p_stack=nan", "world.p_stack must be a finite number"),
        ("generate", "out=", "out must name a folder"),
        ("train", "lr=inf", "lr must be a finite number"),
        ("train", "epochs=100000000", "epochs must be in 1..1000000"),
        ("train", "model.hidden=1000000", "model.hidden must be <= 8192"),
        ("train", "evaluate.n_objects=[0]", r"evaluate.n_objects must all be in 1..1000"),
        ("train", "evaluate.n_graphs=100000000", "evaluate.n_graphs: .* more than the limit"),
        ("train", "evaluate.data_root=", "evaluate.data_root must name a folder"),
        ("train", "out=", "out must name a folder"),
        ("evaluate", "data_root=", "data_root must name a folder"),
        ("evaluate", "n_objects=[5000]", r"n_objects must all be in 1..1000"),
        ("rollout", "episodes=100000000000000000000", "episodes must be in 1..1000000"),
        ("rollout", "expert.grid_step=1e-9", "more than the limit"),
        ("reproduce", "train_graphs=1000000000000", "train_graphs: .* more than the limit"),
        ("reproduce", "eval_objects=[1,5000]", "eval_objects must be <= 1000"),
        ("reproduce", "rollout_objects=[0]", "rollout_objects must be in 1..1000"),
        ("reproduce", "lr=-1", r"lr must be in \(0, 10\]"),
        ("reproduce", "split=banana", "split must be 'graph' or 'episode'"),
        ("reproduce", "seeds=100000", "seeds must list at most 1000"),
        ("reproduce", "out=", "out must name a folder"),
        ("reproduce", "data_root=", "data_root must name a folder"),
    ],
)
def test_bad_values_are_one_line_errors_before_any_work(
    stage, override, message, tmp_path, monkeypatch
) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(PantryError, match=message) as err:
        to_schema(compose_config(stage, [override]))
    assert "\n" not in str(err.value)
    assert not list(tmp_path.iterdir())  # nothing written


def test_strict_json_writes_null_for_non_finite_numbers() -> None:
    text = outputs.strict_json({"a": float("nan"), "b": [float("inf"), 1.5], "c": {"d": float("-inf")}})
    assert json.loads(text) == {"a": None, "b": [None, 1.5], "c": {"d": None}}
    assert "NaN" not in text and "Infinity" not in text


def test_rerun_connect_to_a_dead_address_fails_before_training(tmp_path) -> None:
    from pantry.train.loop import train

    cfg = to_schema(
        compose_config(
            "train", ["rerun=connect", "rerun_url=rerun+http://127.0.0.1:1/proxy", f"out={tmp_path / 'r'}"]
        )
    )
    with pytest.raises(PantryError, match="nothing listens at 127.0.0.1:1"):
        train(cfg)  # the data does not exist: the address was checked first
    assert not list(tmp_path.iterdir())


@pytest.fixture(scope="module")
def rollout_log(tmp_path_factory) -> Path:
    from pantry.rollout.runner import rollout

    out = tmp_path_factory.mktemp("mcap") / "r"
    rollout(
        to_schema(compose_config("rollout", ["n_objects=3", "episodes=12", f"out={out}", "progress=false"]))
    )
    return out / "rollouts.mcap"


def test_a_corrupt_chunk_is_told_from_a_truncated_file(rollout_log: Path, tmp_path) -> None:
    data = rollout_log.read_bytes()
    assert len(read_rollout_log(rollout_log).episodes) == 12
    detected = 0
    for fraction in (0.2, 0.3, 0.4, 0.5, 0.6, 0.7):  # mid-file: the footer stays valid
        flipped = bytearray(data)
        flipped[int(len(data) * fraction)] ^= 0xFF
        (tmp_path / "flip.mcap").write_bytes(bytes(flipped))
        try:
            log = read_rollout_log(tmp_path / "flip.mcap")
        except PantryError as err:
            assert "corrupt" in str(err) and "damaged, not cut short" in str(err) and "\n" not in str(err)
            detected += 1
            continue
        assert len(log.episodes) == 12  # a flip in an index record loses nothing; none is dropped silently
    assert detected >= 3
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    cut = read_rollout_log(tmp_path / "cut.mcap")
    assert 0 < len(cut.episodes) < 12  # truncated: the complete chunks are recovered
