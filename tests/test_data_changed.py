"""A run records the fingerprint of its data; train, evaluate and report notice when it changed,
and malformed checkpoints are one-line errors."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
import torch

from pantry import keys, outputs
from pantry.cli.app import compose_config, to_schema
from pantry.dataset import write_dataset
from pantry.errors import PantryError
from pantry.evaluate.zero_shot import evaluate_run
from pantry.report import write_report
from pantry.rollout.trained_run import load_run
from pantry.train.checkpoint import load_checkpoint, model_from_checkpoint, save_checkpoint
from pantry.train.loop import train
from tests.conftest import generate_config


def _train(data: Path, out: Path):
    return train(
        to_schema(compose_config("train", [f"data={data}", f"out={out}", "epochs=1", "progress=false"]))
    )


def _evaluate(run: Path, *overrides: str):
    cfg = compose_config(
        "evaluate",
        [f"run={run}", "n_objects=[2]", "n_graphs=5", f"data_root={run.parent / 'eval'}", "progress=false",
         f"out={run.parent / 'evaluation'}", *overrides],
    )  # fmt: skip
    return evaluate_run(to_schema(cfg))


def test_data_regenerated_in_place_is_noticed_by_train_evaluate_and_report(tmp_path) -> None:
    data, run = tmp_path / "data", tmp_path / "sweep" / "run"
    write_dataset(data, generate_config("n_graphs=40", "seed=5"))
    _train(data, run)
    assert _train(data, run)["up_to_date"]
    with pytest.raises(PantryError, match="also a training dataset seed"):
        _evaluate(run, "seed=5")
    write_dataset(data, generate_config("n_graphs=40", "seed=9", "overwrite=true"))  # same path, new data
    with pytest.raises(PantryError, match="holds other data now") as err:
        _train(data, run)
    assert "\n" not in str(err.value)
    # the leakage guard trusts the seed the run recorded, not the info.json there now (seed 9)
    with pytest.raises(PantryError, match="holds other data than the run trained on"):
        _evaluate(run, "seed=5")
    write_report(tmp_path / "sweep", tmp_path / "report")
    assert (
        "**Data changed since training:** run `run`" in (tmp_path / "report" / keys.REPORT_FILE).read_text()
    )


@pytest.mark.parametrize(
    "spoil, message",
    [
        (lambda p: p.pop("config"), "holds no training config"),
        (
            lambda p: p["config"]["model"].update(name="transformer"),
            "unusable model config: model.name must be",
        ),
        (lambda p: p["config"]["model"].update(banana=1), "unusable model config"),
        (lambda p: next(iter(p["model"].values())).fill_(float("nan")), "are not finite"),
        (lambda p: p["model"].update({k: torch.zeros(3) for k in list(p["model"])[:1]}), "do not fit model"),
        (lambda p: p.update(model="weights"), "holds no model weights"),
    ],
)
def test_malformed_checkpoints_are_one_line_errors(tmp_path, spoil, message) -> None:
    data, run = tmp_path / "data", tmp_path / "run"
    write_dataset(data, generate_config("n_graphs=20", "seed=5"))
    _train(data, run)
    payload = load_checkpoint(run)
    spoil(payload)
    save_checkpoint(run / keys.CHECKPOINT_FILE, {k: v for k, v in payload.items() if k not in ("format",)})
    with pytest.raises(PantryError, match="does not match the sha256"):
        load_checkpoint(run)  # rewritten after the run: its digest says so first
    # as if the run itself had written it so: the checks behind the digest
    manifest = outputs.read_manifest(run)
    manifest.sha256[keys.CHECKPOINT_FILE] = hashlib.sha256(
        (run / keys.CHECKPOINT_FILE).read_bytes()
    ).hexdigest()
    (run / keys.MANIFEST_FILE).write_text(manifest.to_json())
    with pytest.raises(PantryError, match=message) as err:
        model_from_checkpoint(load_checkpoint(run))
    assert "\n" not in str(err.value)
    with pytest.raises(PantryError, match=message):
        load_run(run)  # the rollout's reader
