"""One rule in train, evaluate and rollout, through the command line: a model with a world
constant built in (geometric's clearance) refuses data or a world with another value, with one
line; a model with none built in (gnn) is scored on any world."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from pantry.cli.app import compose_config, to_schema
from pantry.config import MODEL_FACTS, REFERENCE_FACTS, EvaluateConfig, check_world
from pantry.dataset import write_dataset
from pantry.errors import PantryError
from pantry.evaluate.zero_shot import evaluate_run
from pantry.rollout.runner import resolve_config
from pantry.train.loop import train
from tests import warm
from tests.conftest import generate_config

ROOT = Path(__file__).resolve().parents[2]


def pantry(*args: str) -> subprocess.CompletedProcess:
    return warm.pantry(*args, cwd=ROOT)


@pytest.fixture(scope="module")
def worlds(tmp_path_factory) -> dict[str, Path]:
    """Data of the paper's table (clearance 0.03) and of one with a 0.05 m clearance, and a
    geometric and a gnn run trained on the first."""
    root = tmp_path_factory.mktemp("worlds")
    paths = {"table": root / "table", "wide": root / "wide", "fresh": root / "fresh"}
    write_dataset(paths["table"], generate_config("n_objects=3", "n_graphs=30", "seed=0"))
    # the same world, other states: evaluate refuses a run's own training data
    write_dataset(paths["fresh"], generate_config("n_objects=3", "n_graphs=30", "seed=9"))
    write_dataset(
        paths["wide"], generate_config("n_objects=3", "n_graphs=30", "seed=5", "world.gripper_clearance=0.05")
    )
    for model in ("geometric", "gnn"):
        paths[model] = root / model
        overrides = [f"data={paths['table']}", f"out={paths[model]}", f"model={model}", "epochs=1"]
        train(to_schema(compose_config("train", [*overrides, "progress=false", "batch_size=64"])))
    return paths


def refused(result: subprocess.CompletedProcess, *fragments: str) -> None:
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def test_evaluate_refuses_a_fixed_clearance_on_another_world_and_scores_gnn(worlds, tmp_path) -> None:
    out = tmp_path / "eval"
    refused(
        pantry("evaluate", f"run={worlds['geometric']}", f"data=[{worlds['wide']}]", f"out={out}"),
        "pantry evaluate: error:",
        "gripper_clearance=0.03 (model.clearance)",
        "world.gripper_clearance=0.05",
        str(worlds["wide"]),
    )
    assert not out.exists()  # refused before anything was written
    scored = pantry("evaluate", f"run={worlds['gnn']}", f"data=[{worlds['wide']}]", f"out={out}")
    assert scored.returncode == 0, scored.stderr
    assert (out / "evaluation.parquet").is_file()
    # its own world: scored (in process: the command line's path is the one above)
    same = EvaluateConfig(run=str(worlds["geometric"]), data=[str(worlds["fresh"])], out=str(tmp_path / "g"))
    assert evaluate_run(same)[0]["applicable"]


def test_train_and_rollout_refuse_with_the_same_line(worlds, tmp_path) -> None:
    refused(
        pantry("train", "model=geometric", f"data={worlds['wide']}", "epochs=1", f"out={tmp_path / 'r'}"),
        "pantry train: error:",
        "gripper_clearance=0.03 (model.clearance)",
        "world.gripper_clearance=0.05",
        "model.clearance=0.05",
    )
    rollout = ["rollout", f"run={worlds['geometric']}", "n_objects=3", "episodes=1", "log=false"]
    refused(
        pantry(*rollout, "world_from_run=false", "world.gripper_clearance=0.05", f"out={tmp_path / 'x'}"),
        "pantry rollout: error:",
        "gripper_clearance=0.03 (model.clearance)",
        "the rollout's world has world.gripper_clearance=0.05",
    )
    # gnn has no world constant built in: it plans in that world (resolved here, not run)
    gnn = compose_config(
        "rollout", [f"run={worlds['gnn']}", "world_from_run=false", "world.gripper_clearance=0.05"]
    )
    assert resolve_config(to_schema(gnn))[0].world.gripper_clearance == 0.05


def test_rollout_refuses_a_world_override_that_the_run_would_replace(worlds, tmp_path) -> None:
    # before: the run's world silently replaced world.gripper_clearance=0.05 and the episodes
    # were played on the training table
    rollout = ["rollout", f"run={worlds['gnn']}", "n_objects=3", "episodes=1", "log=false"]
    for override in ("world.gripper_clearance=0.05", "world=table_large", "expert.intermediate=nearest_free"):
        out = tmp_path / override.replace("=", "_")
        refused(
            pantry(*rollout, override, f"out={out}"),
            "pantry rollout: error:",
            f"{override} would be ignored",
            "world_from_run=false",
        )
        assert not out.exists()


def test_the_rule_by_hand() -> None:
    # a model whose world constants are inputs accepts any world, whatever its config says
    fixed = {"clearance": 0.03}
    check_world("gnn", fixed, {"gripper_clearance": 0.05}, "m", "w")  # none built in
    check_world("geometric", fixed, {"gripper_clearance": 0.03 + 1e-12}, "m", "w")  # equal
    check_world("geometric", fixed, None, "m", "w")  # no recorded world
    with pytest.raises(
        PantryError,
        match=r"m is built for gripper_clearance=0.03 \(model.clearance\), but w has world.gripper_clearance=0.05",
    ):
        check_world("geometric", fixed, {"gripper_clearance": 0.05}, "m", "w")
    with pytest.raises(PantryError, match="m is built for gripper_clearance=0.03"):
        check_world("tree", fixed, {"gripper_clearance": 0.02}, "m", "w")
    for facts in [*MODEL_FACTS.values(), *REFERENCE_FACTS.values()]:
        assert not (facts.world_inputs and facts.fixed_world)  # inputs or built in, never both
