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
    rolled = {(r["run"], r["policy"], r["n_objects"]): r for r in rollouts}
    geometric = {(p, n) for (run, p, n) in rolled if run == "train/geometric_s0"}
    assert geometric == {
        (p, n) for p in ("expert", "masked", "ordered", "verified", "lookahead") for n in (5, 12)
    }
    # model_rollouts: learned's first seed too, each entry its own policies, counts and episodes
    assert {(p, n, r["episodes"]) for (run, p, n), r in rolled.items() if run == "train/learned_s0"} == {
        ("masked", 5, 3),
        ("masked", 12, 1),
        ("ordered", 5, 2),
    }
    # the expert solved each count's scenes once for both models: scene k is the same scene
    expert = [
        pq.read_table(out / "train" / f"{m}_s0" / "rollout_masked_n5" / keys.EPISODES_FILE).to_pylist()
        for m in ("geometric", "learned")
    ]
    assert [e["expert_steps"] for e in expert[0]] == [e["expert_steps"] for e in expert[1]][:2]
    # model_runs: learned trains on datasets of its own size (60 states per count, split over 2
    # worlds: the protocol's and one drawn around it), 3 epochs, 90 % of them in the training
    # split, intermediate labels smoothed; the others on the profile's 40 in its world
    import yaml

    from pantry.dataset import read_info

    learned = yaml.safe_load((out / "train" / "learned_s0" / keys.CONFIG_YAML).read_text())
    assert [str(Path(d).relative_to(out / "datasets")) for d in learned["data"]] == [
        f"varied_g60_w2_b1_s0/n{n}_w{i}" for n in (1, 3, 5) for i in (0, 1)
    ]
    assert (learned["epochs"], learned["train_fraction"], learned["test_fraction"]) == (3, 0.9, 0.05)
    assert learned["intermediate_smoothing"] == 0.1
    infos = [read_info(d)["config"] for d in learned["data"]]
    assert [i["n_graphs"] for i in infos] == [30] * 6
    gnn_world = read_info(
        yaml.safe_load((out / "train" / "gnn_s0" / keys.CONFIG_YAML).read_text())["data"][0]
    )
    assert all(i["world"] == gnn_world["config"]["world"] for i in infos[0::2])  # w0: the protocol's world
    assert all(i["world"] != gnn_world["config"]["world"] for i in infos[1::2])  # w1: drawn around it
    gnn = yaml.safe_load((out / "train" / "gnn_s0" / keys.CONFIG_YAML).read_text())
    assert [Path(d).name for d in gnn["data"]] == ["n1_s0", "n3_s0", "n5_s0"] and gnn["epochs"] == 2
    # the 12-object scenes sampled on the grown table (world=table_large)
    info = read_info(next((out / "datasets" / "eval").glob("n12_*")))
    assert info["config"]["world"]["grow_from"] == 10
    episodes = {(p, n): r["episodes"] for (run, p, n), r in rolled.items() if run == "train/geometric_s0"}
    assert episodes[("masked", 5)] == 2 and episodes[("masked", 12)] == 1  # one count per rollout count
    # the learning curve: 10 and 20 states per count (3 counts) and the main runs' 40; learned:
    # its own curve_graphs (10 per count) and its main run (60 per count)
    curve = pq.read_table(out / "curve" / "learning_curve.parquet").to_pylist()
    assert sorted((r["model"], r["train_states"], r["epochs"]) for r in curve) == sorted(
        [(m, k, e) for m in ("gnn", "geometric") for k, e in ((30, 8), (60, 4), (120, 2))]
        + [("learned", 30, 12), ("learned", 180, 3)]  # 40 / 10 = 4x, capped at 4; 60 / 10 capped at 4
    )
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
    _check_issue21_rows(report, results, rolled)
    # every stage's wall and CPU seconds, the training's CPU per model, in stage_seconds.json and
    # the report's table
    seconds = json.loads((out / "stage_seconds.json").read_text())
    stages = [k for k in seconds if not k.endswith(", CPU") and not k.startswith(("train ", "total"))]
    assert {"rollout 13 configs", "evaluate 4 runs", "learning curve", "plans against the shortest"} <= set(
        stages
    )
    assert all(seconds[f"{k}, CPU"] >= 0 for k in stages)
    timing = _section(report, "Wall and CPU time per stage")
    assert _row(timing, "rollout 13 configs")[1:] == [
        f"{seconds['rollout 13 configs']:.1f}",
        f"{seconds['rollout 13 configs, CPU']:.1f}",
    ]
    cpu = seconds["train learned, CPU per run"]
    assert _row(_section(report, "Training runs"), "learned")[7] == f"{cpu:.1f}"
    tree_info = (out / "reference" / "tree.json").read_text()
    # a second run is up to date: no stage trains, scores or rolls out again
    again: list[str] = []
    reproduce(
        to_schema(compose_config("reproduce", ["profile=beyond_smoke", f"out={out}", "progress=false"])),
        again.append,
    )
    assert (out / "reference" / "tree.json").read_text() == tree_info


def _section(report: str, title: str) -> list[str]:
    """The table lines of REPORT.md's section `title`."""
    part = report.split(f"### {title}", 1)[1].split("\n### ", 1)[0]
    return [line for line in part.splitlines() if line.startswith("| ")]


def _row(lines: list[str], first: str) -> list[str]:
    (found,) = [line for line in lines if line.startswith(f"| {first} |")]
    return [cell.strip() for cell in found.strip().strip("|").split("|")]


def _check_issue21_rows(report: str, results: list[dict], rolled: dict) -> None:
    """profile=beyond_smoke's issue-21 rows, each against results.parquet, rollouts.parquet or
    what the profile asked for: a missing or mislabelled row fails here."""
    evals = [r for r in results if r["source"] == "eval"]
    # training: learned's 60 states per count of 1, 3 and 5 objects, 3 epochs, one seed
    training = _section(report, "Training runs")
    assert _row(training, "learned")[1:6] == ["learns from geometry", "180", "5", "3", "1"]
    assert _row(training, "geometric")[1:6] == ["given the world's predicates", "120", "5", "2", "1"]
    command = "n5_w1]' seed=0 epochs=3 train_fraction=0.9 test_fraction=0.05 lr_schedule=cosine intermediate_smoothing=0.1`"
    assert "`pantry train model=learned 'data=[" in report and command in report
    # recall per class: each cell the results row's recalls, target / leave / intermediate
    recall = _section(report, "Recall per class on fresh states")
    header = [c.strip() for c in recall[0].strip("|").split("|")]
    learned5 = next(r for r in evals if r["run"] == "train/learned_s0" and r["n_objects"] == 5)
    cell = _row(recall, "5")[header.index("learned")]
    shown = [learned5[f"recall_{k}"] for k in keys.LABEL_NAMES]
    assert cell == " / ".join("–" if v is None else f"{100 * v:.1f}" for v in shown)
    # issue 21's goals: one row per goal, learned's values, unmet or unmeasured where so
    goals = _section(report, "Issue 21's goals: learned (learns from geometry)")
    assert len(goals) == 1 + 11  # the header, 2 training rows, 4 accuracy, 3 closed loop, 2 steps
    low = min((r for r in evals if r["run"] == "train/learned_s0"), key=lambda r: r["accuracy"])
    accuracy = _row(goals, "fresh accuracy ≥ 99.5 % at n = 1–20")
    assert accuracy[1].startswith(f"lowest {100 * low['accuracy']:.2f} % (n = {low['n_objects']}")
    assert "not measured at n = 2, 3, 4, 6," in accuracy[1] and accuracy[2] == "**no**"
    assert _row(goals, "fresh accuracy ≥ 98.0 % at n = 100")[1:] == ["not measured", "–"]
    assert _row(goals, "closed loop masked ≥ 99.5 % of 500 episodes at n = 15")[1:] == ["not run", "–"]
    assert _row(goals, "training states ≤ 200,000, scenes ≤ 10 objects")[1:] == [
        "180 states, ≤ 5 objects",
        "yes",
    ]
    steps = _row(goals, "mean steps ≤ 1.01x the expert's (masked)")
    want = [rolled[("train/learned_s0", "masked", n)]["mean_steps_ratio"] for n in (5, 12)]
    assert steps[1] == ", ".join("–" if v is None else f"{v:.3f} at n = {n}" for n, v in zip((5, 12), want))
    assert steps[2] == ("yes" if None not in want and max(want) <= 1.01 else "**no**")


def test_model_runs_and_rollouts_change_only_the_model_they_name(tmp_path) -> None:
    from pantry.reproduce.protocol import main_generators, rollout_configs, train_configs

    cfg = to_schema(compose_config("reproduce", ["profile=beyond_smoke", f"out={tmp_path}"]))
    runs = {Path(r.out).name: r for r in train_configs(cfg, protocol.main_data(cfg))}
    assert runs["learned_s0"].epochs == 3 and runs["learned_s0"].train_fraction == 0.9
    assert runs["gnn_s0"].epochs == 2 and runs["gnn_s0"].train_fraction == 0.7  # TrainConfig's default
    assert runs["gnn_s0"].lr_schedule == runs["learned_s0"].lr_schedule == "cosine"  # the profile's, kept
    # one dataset per count for each size: the profile's 40 and learned's 60 (in the
    # protocol's world alone here: the profile's own worlds_per_count is checked below)
    plain = to_schema(
        compose_config(
            "reproduce",
            [
                "profile=beyond_smoke",
                f"out={tmp_path}",
                "model_runs.learned.worlds_per_count=0",
                "model_runs.learned.base_share=0",
            ],
        )
    )
    sizes = sorted((Path(g.out).name, g.n_graphs) for g in main_generators(plain))
    assert sizes == sorted([(f"n{n}_s0", 40) for n in (1, 3, 5)] + [(f"n{n}_g60_s0", 60) for n in (1, 3, 5)])
    assert next(r for r in train_configs(plain, protocol.main_data(plain)) if "learned" in r.out).data == [
        f"{plain.data_root}/n{n}_g60_s0" for n in (1, 3, 5)
    ]
    learned = [
        (j.policy.name, j.n_objects, j.episodes) for j in rollout_configs(cfg) if "learned_s0" in j.run
    ]
    assert sorted(learned) == [("masked", 5, 3), ("masked", 12, 1), ("ordered", 5, 2)]


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("+model_runs.mlp={epochs: 2}", r"model_runs.mlp: 'mlp' is not one of the trained models"),
        ("+model_runs.gnn={lr: 0.1}", r"model_runs.gnn takes train_graphs, epochs, seeds"),
        ("+model_runs.gnn={seeds: 2}", r"model_runs.gnn.seeds must be a count in 1..1"),
        ("+model_runs.gnn={train_graphs: 20}", r"model_runs.gnn.curve_graphs must be counts in 10..19"),
        (
            "model_rollouts=[{model: geometric, policies: [masked], objects: [5], episodes: [4]}]",
            r"model_rollouts\[0\]: geometric masked at n=5 comes twice",
        ),
        (
            "model_rollouts=[{model: learned, policies: [masked], objects: [5, 12], episodes: [4]}]",
            r"model_rollouts\[0\].episodes must be one count",
        ),
    ],
)
def test_a_bad_model_run_or_rollout_is_one_line(override: str, message: str) -> None:
    from pantry.errors import PantryError

    with pytest.raises(PantryError, match=message):
        to_schema(compose_config("reproduce", ["profile=beyond_smoke", override]))


def test_model_runs_can_train_on_worlds_drawn_around_the_protocols(tmp_path) -> None:
    """worlds_per_count: learned's datasets split over worlds of pantry.dataset.varied, the rest
    of the models on the protocol's own world."""
    varied = pytest.importorskip("pantry.dataset.varied")
    from pantry.reproduce.protocol import main_generators, train_configs

    overrides = ["profile=beyond_smoke", f"out={tmp_path}", "model_runs.learned.worlds_per_count=2"]
    overrides += ["model_runs.learned.base_share=1"]
    cfg = to_schema(compose_config("reproduce", overrides))
    gens = main_generators(cfg)
    own = [g for g in gens if "/varied_" in g.out]
    want = varied.varied_datasets(cfg.world, cfg.expert, [1, 3, 5], 60, 2, 0, "x", 1)
    assert [(g.n_objects, g.n_graphs, g.seed, g.world) for g in own] == [
        (g.n_objects, g.n_graphs, g.seed, g.world) for g in want
    ]
    assert (
        own[0].world == cfg.world and own[1].world != cfg.world
    )  # base_share 1: the first is the protocol's
    runs = {Path(r.out).name: r for r in train_configs(cfg, protocol.main_data(cfg))}
    assert runs["learned_s0"].data == [g.out for g in own]
    assert all(g.world == cfg.world for g in gens if g not in own) and runs[
        "gnn_s0"
    ].data == protocol.main_data(cfg)


def test_profile_beyond_trains_learned_as_experiment_learned_worlds(tmp_path) -> None:
    """The profile's learned run and `pantry train experiment=learned_worlds`: the same options,
    model and datasets (by name; scripts/varied_data.py's generator configs are the profile's)."""
    from pantry.dataset.varied import varied_datasets
    from pantry.reproduce.protocol import main_generators, train_configs

    cfg = to_schema(compose_config("reproduce", ["profile=beyond", f"out={tmp_path}"]))
    (mine,) = [
        r for r in train_configs(cfg, protocol.main_data(cfg)) if Path(r.out).name.startswith("learned_")
    ]
    theirs = to_schema(compose_config("train", ["experiment=learned_worlds"]))
    same = ("seed", "epochs", "batch_size", "lr", "split", "train_fraction", "test_fraction", "lr_schedule")
    same += ("intermediate_smoothing", "select", "threads", "model")
    assert {k: getattr(mine, k) for k in same} == {k: getattr(theirs, k) for k in same}
    assert [Path(d).name for d in mine.data] == [Path(d).name for d in theirs.data]
    script = varied_datasets(
        cfg.world, cfg.expert, list(range(1, 11)), 20000, 8, 0, "x", 2
    )  # varied_data.py's
    made = {g.out: g for g in main_generators(cfg)}
    for path, want in zip(mine.data, script, strict=True):
        got = made[path]
        assert (got.n_objects, got.n_graphs, got.seed, got.world, got.expert) == (
            want.n_objects, want.n_graphs, want.seed, want.world, want.expert
        )  # fmt: skip


def test_profile_beyond_measures_every_count_and_episode_count_issue_21_sets_a_goal_at(tmp_path) -> None:
    """Every goal row of REPORT.md's issue-21 table has its measurement in profile=beyond."""
    from pantry.report.goals import ACCURACY_GOALS, CLOSED_LOOP_GOALS, GOAL_MODEL
    from pantry.reproduce.protocol import rollout_configs

    cfg = to_schema(compose_config("reproduce", ["profile=beyond", f"out={tmp_path}"]))
    assert GOAL_MODEL in cfg.models
    assert {n for counts, _ in ACCURACY_GOALS for n in counts} <= set(cfg.eval_objects)
    masked = {
        (j.n_objects, j.episodes)
        for j in rollout_configs(cfg)
        if j.policy.name == "masked" and Path(j.run).name == f"{GOAL_MODEL}_s0"
    }
    assert {(n, episodes) for n, episodes, _ in CLOSED_LOOP_GOALS} <= masked
    own = cfg.runs_of(GOAL_MODEL)
    assert own["train_graphs"] * len(cfg.train_objects) <= 200_000 and max(cfg.train_objects) <= 10
