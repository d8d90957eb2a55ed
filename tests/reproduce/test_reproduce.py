"""`pantry reproduce profile=smoke`: the paper's protocol end to end on tiny sizes, and sweeps."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from pantry import keys
from pantry.cli.app import compose_config, to_schema
from pantry.reproduce import protocol
from pantry.reproduce.protocol import reproduce
from pantry.train.state import finished
from tests.warm import pantry

ROOT = Path(__file__).resolve().parents[2]
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def smoke(tmp_path_factory) -> tuple[Path, list[str]]:
    out = tmp_path_factory.mktemp("smoke") / "paper"
    lines: list[str] = []
    reproduce(
        to_schema(compose_config("reproduce", ["profile=smoke", f"out={out}", "progress=false"])),
        lines.append,
    )
    return out, lines


def test_smoke_protocol_writes_every_artifact(smoke) -> None:
    out, lines = smoke
    stages = [line.split("]")[0][1:] for line in lines]
    assert stages[0] == "generate training data" and stages[-1] == "total"
    assert {"train 6 runs", "evaluate 6 runs", "rollout 2 configs", "report"} <= set(stages)
    results = pq.read_table(out / "report" / keys.RESULTS_FILE).to_pylist()
    # one row per run and evaluated object count: 3 models x 2 seeds x 4 counts
    assert len(results) == 3 * 2 * 4
    assert {(r["model"], r["seed"], r["n_objects"]) for r in results} == {
        (m, s, n) for m in ("gnn", "mlp", "baseline") for s in (0, 1) for n in (1, 3, 5, 6)
    }
    mlp_other = [r for r in results if r["model"] == "mlp" and r["n_objects"] != 5]
    assert mlp_other and not any(r["applicable"] for r in mlp_other)
    for name in ("fig5_zero_shot.png", "fig6_test_accuracy.png"):
        assert (out / "report" / "figures" / name).read_bytes()[:8] == PNG
    rollouts = pq.read_table(out / "report" / keys.ROLLOUTS_FILE).to_pylist()
    assert {(r["policy"], r["n_objects"]) for r in rollouts} == {("expert", 5), ("masked", 5)}
    assert [r["success_rate"] for r in rollouts if r["policy"] == "expert"] == [1.0]
    assert (out / "report" / "figures" / "rollout_success.png").read_bytes()[:8] == PNG
    report = (out / "report" / keys.REPORT_FILE).read_text()
    gnn_test = sorted({r["test_accuracy"] for r in results if r["model"] == "gnn"})
    assert f"{100 * sum(gnn_test) / len(gnn_test):.1f} %" in report


def test_second_run_redoes_nothing(smoke, monkeypatch) -> None:
    out, _ = smoke
    checkpoint = out / "train" / "gnn_s0" / keys.CHECKPOINT_FILE
    report = out / "report" / keys.REPORT_FILE
    stamps = checkpoint.stat().st_mtime_ns, report.stat().st_mtime_ns

    def no_workers(*args, **kwargs):
        raise AssertionError("an up-to-date protocol must not start worker processes")

    monkeypatch.setattr(protocol.futures, "ProcessPoolExecutor", no_workers)
    result = reproduce(
        to_schema(compose_config("reproduce", ["profile=smoke", f"out={out}", "jobs=2", "progress=false"])),
        lambda _: None,
    )
    assert (checkpoint.stat().st_mtime_ns, report.stat().st_mtime_ns) == stamps
    assert len(result["finals"]) == 6
    # what `pantry reproduce` prints from them: each model's test accuracy over its seeds
    assert {m: len(accs) for m, accs in protocol.summarise_finals(result["finals"]).items()} == {
        "gnn": 2,
        "mlp": 2,
        "baseline": 2,
    }


def test_up_to_date_protocol_never_imports_torch(smoke) -> None:
    """Deciding that everything is up to date reads manifests and fingerprints, not checkpoints:
    importing torch alone costs seconds on a loaded machine."""
    out, _ = smoke
    script = (
        "import sys\n"
        "from pantry.cli.app import compose_config, to_schema\n"
        "from pantry.reproduce.protocol import reproduce\n"
        f"cfg = to_schema(compose_config('reproduce', ['profile=smoke', 'out={out}', 'progress=false']))\n"
        "result = reproduce(cfg, lambda _: None)\n"
        "print(len(result['finals']), 'torch' in sys.modules)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["6", "False"]


def test_a_run_is_plainly_finished_only_with_its_own_config_and_data(smoke) -> None:
    out, _ = smoke
    cfg = to_schema(compose_config("reproduce", ["profile=smoke", f"out={out}", "progress=false"]))
    train_data = [f"{cfg.data_root}/n{n}_s{cfg.train_seed}" for n in cfg.train_objects]
    run = next(r for r in protocol.train_configs(cfg, train_data) if r.out.endswith("/gnn_s0"))
    assert finished(run)
    assert not finished(dataclasses.replace(run, lr=run.lr * 2))  # another config trains anew
    assert not finished(dataclasses.replace(run, epochs=run.epochs + 1))  # more epochs extend it
    more_data = [train_data[0], str(next((Path(cfg.data_root) / "eval").glob("n5_*")))]
    assert not finished(dataclasses.replace(run, data=more_data))  # other data trains anew
    assert not finished(dataclasses.replace(run, out=str(out / "train" / "nowhere")))


@pytest.mark.parametrize("launcher", ["joblib", "submitit_local"])
def test_two_job_sweep_through_a_launcher(launcher: str, smoke, tmp_path) -> None:
    out, _ = smoke
    data = out / "datasets" / "n5_s0"
    result = pantry(
        "train",
        "-m",
        "seed=0,1",
        f"data={data}",
        "epochs=1",
        "progress=false",
        f"hydra/launcher={launcher}",
        f"out={tmp_path}/sweep/${{model.name}}_s${{seed}}",
    )
    assert result.returncode == 0, result.stderr[-2000:]
    for seed in (0, 1):
        run = tmp_path / "sweep" / f"gnn_s{seed}"
        assert (run / keys.CHECKPOINT_FILE).is_file() and (run / keys.METRICS_JSON).is_file()
    # the sweep's record sits in a folder of its own, not loose beside the runs
    assert not (tmp_path / "sweep" / "multirun.yaml").exists()
    (record,) = (tmp_path / "sweep" / "sweeps").glob("*/multirun.yaml")
    assert "seed=0,1" in record.read_text()
    for seed in (0, 1):
        made = json.loads((tmp_path / "sweep" / f"gnn_s{seed}" / keys.PROVENANCE_FILE).read_text())
        assert f"seed={seed}" in made["overrides"] and made["stage"] == "train"


def test_basic_launcher_sweep_trains_the_seeds_in_one_stack(smoke, tmp_path) -> None:
    out, _ = smoke
    data = out / "datasets" / "n5_s0"
    args = ["train", "-m", "seed=0,1", f"data={data}", "epochs=1", "progress=false"]
    args.append(f"out={tmp_path}/sweep/${{model.name}}_s${{seed}}")
    result = pantry(*args)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.count("wrote ") == 2
    for seed in (0, 1):
        assert (tmp_path / "sweep" / f"gnn_s{seed}" / keys.METRICS_JSON).is_file()


def test_every_model_is_built_from_its_conf_model_file(tmp_path) -> None:
    """`models=[...]` builds each network exactly as its conf/model/<name>.yaml says."""
    import yaml

    from pantry.reproduce.protocol import train_configs

    names = sorted(p.stem for p in (ROOT / "conf" / "model").glob("*.yaml"))
    cfg = to_schema(
        compose_config(
            "reproduce",
            ["profile=smoke", f"out={tmp_path}", f"models=[{','.join(names)}]", "rollout_policies=[]"],
        )
    )
    runs = {Path(r.out).name.rsplit("_s", 1)[0]: r for r in train_configs(cfg, ["data"]) if r.seed == 0}
    assert sorted(runs) == names
    for name in names:
        written = yaml.safe_load((ROOT / "conf" / "model" / f"{name}.yaml").read_text())
        built = runs[name].model
        for key, value in written.items():
            if not (name == "mlp" and key == "n_objects"):  # the mlp's input follows train_objects
                assert getattr(built, key) == value, (name, key)


def test_geometric_takes_the_clearance_of_the_protocols_world(tmp_path) -> None:
    """profile=sim trains on world=sim, whose gripper clearance (0.05 m) is not the table's 0.03."""
    from pantry.reproduce.protocol import train_configs

    for profile, clearance in (("sim", 0.05), ("beyond", 0.03)):
        cfg = to_schema(compose_config("reproduce", [f"profile={profile}", f"out={tmp_path}"]))
        assert cfg.world.gripper_clearance == clearance
        (geometric,) = [
            r for r in train_configs(cfg, ["data"]) if r.model.name == "geometric" and r.seed == 0
        ]
        assert geometric.model.clearance == clearance


def test_beyond_smoke_runs_every_stage(tmp_path) -> None:
    """profile=beyond on tiny sizes: mixed training counts, the new models, the verified and lookahead planners."""
    out = tmp_path / "beyond"
    lines: list[str] = []
    reproduce(
        to_schema(compose_config("reproduce", ["profile=beyond_smoke", f"out={out}", "progress=false"])),
        lines.append,
    )
    results = pq.read_table(out / "report" / keys.RESULTS_FILE).to_pylist()
    models = ("gnn", "relational_plus", "geometric", "learned")
    assert {r["run"] for r in results} == {f"train/{m}_s0" for m in models}
    assert {r["n_objects"] for r in results if r["source"] == "eval"} == {1, 5, 12}
    rollouts = pq.read_table(out / "report" / keys.ROLLOUTS_FILE).to_pylist()
    assert {(r["policy"], r["n_objects"]) for r in rollouts} == {
        (p, n) for p in ("expert", "masked", "ordered", "verified", "lookahead") for n in (5, 12)
    }
    # the 12-object scenes sampled on the grown table (world=table_large)
    from pantry.dataset import read_info

    info = read_info(next((out / "datasets" / "eval").glob("n12_*")))
    assert info["config"]["world"]["grow_from"] == 10
    episodes = {(r["policy"], r["n_objects"]): r["episodes"] for r in rollouts}
    assert episodes[("masked", 5)] == 2 and episodes[("masked", 12)] == 1  # one count per rollout count
    # the learning curve: 10 and 20 states per count (3 counts) and the main runs' 40
    curve = pq.read_table(out / "curve" / "learning_curve.parquet").to_pylist()
    assert sorted((r["model"], r["train_states"]) for r in curve) == sorted(
        (m, k) for m in ("gnn", "geometric") for k in (30, 60, 120)
    )
    assert {r["epochs"] for r in curve if r["train_states"] == 30} == {2 * 4}  # 40 / 10 = 4x, capped at 4
    report = (out / "report" / keys.REPORT_FILE).read_text()
    assert "### Learning curve" in report and "figures/learning_curve.png" in report
    assert (
        "figures/rollout_steps.png" in report and (out / "report" / "figures" / "rollout_steps.png").is_file()
    )
    # what each model is handed, from pantry.config.MODEL_FACTS
    assert "| geometric | given the world's predicates | only its own gripper_clearance" in report
    assert "| relational_plus | learns from geometry | any world (none built in) |" in report
    # the rule-based reference: fitted once, scored on every evaluation count and on the worlds
    # whose clearance is its own; its cells are tree.parquet's values
    tree = pq.read_table(out / "reference" / "tree.parquet").to_pylist()
    assert sorted(r["n_objects"] for r in tree if not r["world"]) == [1, 5, 12]
    assert {r["world"] for r in tree if r["world"]} == {"training", "table_1.2x0.9", "cubes"}
    accuracy_rows = report.split("### Fresh-state accuracy per object count, every model", 1)[1]
    five = next(line for line in accuracy_rows.splitlines() if line.startswith("| 5 |"))
    tree5 = next(r for r in tree if r["n_objects"] == 5 and not r["world"])
    assert five.rstrip(" |").endswith(f"{100 * tree5['accuracy']:.1f} %")
    # unseen worlds: no model retrained, geometric (a fixed clearance) refused in the 0.06 m world
    worlds = report.split("### Worlds no model was trained in", 1)[1].split("###", 1)[0]
    row = next(line for line in worlds.splitlines() if line.startswith("| clearance_0.06 |"))
    assert row.count("refused") == 2  # geometric and the tree
    assert not (out / "worlds" / "clearance_0.06" / "geometric_s0").exists()
    # learned takes the clearance as an input: the one run serves that world too
    served = out / "worlds" / "clearance_0.06" / "learned_s0"
    assert (served / "eval" / "evaluation.parquet").is_file() and (served / "rollout_masked_n5").is_dir()
    assert "| learned | learns from geometry | any world (its constants are inputs) |" in report
    assert not list((out / "worlds").rglob("checkpoint.pt"))
    gnn = pq.read_table(out / "worlds" / "cubes" / "gnn_s0" / "eval" / "evaluation.parquet").to_pylist()[0]
    assert gnn["n_objects"] == 5 and gnn["n_graphs"] == 10
    cubes = next(line for line in worlds.splitlines() if line.startswith("| cubes |"))
    assert f"{100 * gnn['accuracy']:.1f} %" in cubes
    labels = json.loads((out / "worlds" / "table_1.2x0.9" / "labels.json").read_text())
    assert labels["training_states"]["relabelled_share"] == 0.0  # the larger table holds every goal
    tree_info = (out / "reference" / "tree.json").read_text()
    # a second run is up to date: no stage trains, scores or rolls out again
    again: list[str] = []
    reproduce(
        to_schema(compose_config("reproduce", ["profile=beyond_smoke", f"out={out}", "progress=false"])),
        again.append,
    )
    assert (out / "reference" / "tree.json").read_text() == tree_info
