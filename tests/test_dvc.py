"""The DVC pipeline, run for real: in a scratch git repository made from this checkout.

The pipeline test runs a tiny profile (one model, one seed, one evaluation count)
so that its six stages fit CI; the paper's and smoke profiles go through the very
same dvc.yaml. DVC's analytics are off and its site cache lives in the scratch
folder.
"""

from __future__ import annotations

import ast
import csv
import hashlib
import io
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from pantry import keys
from pantry.cli.app import compose_config, to_schema
from tests.warm import WARM

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
DVC = str(BIN / "dvc")
PROFILE = "params.yaml"  # composed from conf/dvc_params.yaml (the paper profile) by DVC
WORLD = "conf/world/table.yaml"
OFFLINE_PAGE = ".dvc/plots/offline.html"
REPORT_METRICS = "reports/dvc/metrics.json"  # dvc.yaml's one metrics file
OWN = ["train/gnn_s0", "eval/gnn_s0", "rollout/masked_n3"]  # TINY's runs, each with its own metrics.json
# Small enough for CI, and every stage kind still runs: generate, generate_eval, train, evaluate,
# rollout, report.
TINY = {
    "train_graphs": 40,
    "eval_objects": [3],
    "eval_graphs": 20,
    "models": ["gnn"],
    "seeds": [0],
    "epochs": 2,
    "rollout_policies": ["masked"],
    "rollout_objects": [3],
    "rollout_episodes": 2,
}
TINY_STAGES = {"generate", "generate_eval@3", "train@gnn-0", "evaluate@gnn-0", "rollout@masked-3", "report"}


def run(args: list[str], cwd: Path, env: dict, check: bool = True) -> subprocess.CompletedProcess:
    result = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True)
    if check:
        assert result.returncode == 0, f"{args}: {result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    return result


def git(path: Path, env: dict, *args: str) -> str:
    return run(["git", *args], path, env).stdout


def ran(output: str) -> set[str]:
    """The stages a `dvc repro` / `dvc exp run` log says it ran."""
    return set(re.findall(r"Running stage '([^']+)'", output))


def checkout_files() -> list[str]:
    """The checkout's files as git sees them (tracked, plus new files not ignored)."""
    listed = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split("\n")
    return [name for name in listed if name and (ROOT / name).is_file()]


def scratch_repo(path: Path, profile: dict | None = None) -> dict:
    """A git + DVC repository at `path` holding this checkout, the profile narrowed to `profile`."""
    for name in checkout_files():
        (path / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, path / name)
    shutil.rmtree(path / ".dvc", ignore_errors=True)
    env = os.environ | {
        "DVC_NO_ANALYTICS": "1",
        # the scratch repo's conf/, not the checkout's that the installed `pantry` would find first
        "PANTRY_CONFIG_DIR": str(path / "conf"),
        # dvc runs `pantry` from PATH: the warm one (tests/warm.py), then the venv's tools
        "PATH": f"{WARM.shim()}{os.pathsep}{BIN}{os.pathsep}{os.environ['PATH']}",
        "GIT_AUTHOR_NAME": "t",
        "GIT_AUTHOR_EMAIL": "t@t",
        "GIT_COMMITTER_NAME": "t",
        "GIT_COMMITTER_EMAIL": "t@t",
    }
    if profile:
        values = yaml.safe_load((path / PROFILE).read_text()) | profile
        (path / PROFILE).write_text(yaml.safe_dump(values, sort_keys=False))
    git(path, env, "init", "-q")
    run([DVC, "init", "-q"], path, env)
    # the checkout's offline plots page (scripts/dvc_plots_template.py), as its .dvc/config names it
    (path / OFFLINE_PAGE).parent.mkdir(parents=True, exist_ok=True)
    shutil.copy2(ROOT / OFFLINE_PAGE, path / OFFLINE_PAGE)
    run([DVC, "config", "plots.html_template", "plots/offline.html"], path, env)
    run([DVC, "config", "core.site_cache_dir", str(path.parent / "dvc-site")], path, env)
    run([DVC, "config", "core.analytics", "false"], path, env)
    git(path, env, "add", "-A")
    git(path, env, "commit", "-qm", "pantry")
    return env


def digests(folder: Path) -> dict[str, str]:
    """sha256 of every file under `folder`, by relative path."""
    return {
        p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def numbers_only(value: object) -> bool:
    if isinstance(value, dict):
        return all(numbers_only(v) for v in value.values())
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def test_one_protocol_dvc_and_reproduce_read_the_same_profile() -> None:
    """Every value dvc.yaml interpolates comes from the profile that `pantry reproduce` composes."""
    pipeline = yaml.safe_load((ROOT / "dvc.yaml").read_text())
    assert "vars" not in pipeline  # params.yaml, DVC's default, is the one source
    profile = yaml.safe_load((ROOT / PROFILE).read_text())
    # the committed file is what `dvc exp run` composes (the paper profile by default)
    assert profile == composed_params([]) == composed_params(["profile=paper"]), "params.yaml is stale"
    used = set(re.findall(r"\$\{(\w+)", (ROOT / "dvc.yaml").read_text())) - {"item"}
    assert used <= set(profile), f"dvc.yaml uses keys the profile lacks: {used - set(profile)}"
    composed = to_schema(compose_config("reproduce", ["profile=paper"]))
    for key in used:
        value = profile[key]
        if isinstance(getattr(composed, key), list) and not isinstance(value, list):
            value = [value]  # a count the config keeps as a one-element list (train_objects)
        assert getattr(composed, key) == value, key
    # every stage's params point at the same file, and at keys it holds
    for stage in pipeline["stages"].values():
        for entry in stage.get("params", []):
            ((file, names),) = entry.items()
            assert file == PROFILE and set(names) <= set(profile)


def composed_params(overrides: list[str]) -> dict:
    """What DVC writes to params.yaml before `dvc exp run -S <overrides>`: its own Hydra
    composition of .dvc/config's [hydra] config."""
    import tempfile

    from dvc.utils.hydra import compose_and_dump

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "params.yaml"
        compose_and_dump(out, str(ROOT / "conf"), None, "dvc_params", "", overrides)
        return yaml.safe_load(out.read_text())


def test_dvc_exp_run_picks_a_profile_by_name(tmp_path) -> None:
    """`dvc exp run -S profile=smoke` composes params.yaml from conf/profile/smoke.yaml, and the
    pipeline's stages become the smoke profile's (no edit of dvc.yaml)."""
    path = tmp_path / "repo"
    env = scratch_repo(path)
    for line in ("hydra.enabled true", "hydra.config_dir conf", "hydra.config_name dvc_params"):
        run([DVC, "config", *line.split()], path, env)  # scratch_repo's `dvc init` starts a fresh config
    git(path, env, "commit", "-qam", "hydra")
    # --dry prints each stage's command as it goes (it stops at the first whose inputs are absent)
    result = run([DVC, "exp", "run", "--dry", "-S", "profile=smoke"], path, env, check=False)
    smoke = yaml.safe_load((ROOT / "conf/profile/smoke.yaml").read_text())
    commands = re.findall(r"> (pantry .*)", result.stdout)
    assert commands[0] == (
        f"pantry generate n_objects={smoke['train_objects']} n_graphs={smoke['train_graphs']} "
        f"seed={smoke['train_seed']} out=datasets/dvc/train progress=false"
    )
    evaluated = {stage for stage in ran(result.stdout) if stage.startswith("generate_eval@")}
    assert evaluated == {f"generate_eval@{n}" for n in smoke["eval_objects"]}  # not the paper's 1..15
    assert yaml.safe_load((ROOT / PROFILE).read_text())["train_graphs"] != smoke["train_graphs"]


def imported_files(start: list[Path]) -> set[str]:
    """The pantry source files that `start` imports, transitively, read from the code (lazy imports too)."""
    seen: set[str] = set()
    todo = list(start)
    while todo:
        file = todo.pop()
        relative = file.relative_to(ROOT).as_posix()
        if relative in seen:
            continue
        seen.add(relative)
        for node in ast.walk(ast.parse(file.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
            for name in names:
                if name.split(".")[0] != "pantry":
                    continue
                parts = name.split(".")
                for depth in range(1, len(parts) + 1):  # a module imports its packages' __init__ too
                    base = ROOT.joinpath(*parts[:depth])
                    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
                        if candidate.is_file():
                            todo.append(candidate)
    return seen


def test_every_stage_depends_on_the_code_it_imports() -> None:
    """A stage's deps cover every pantry module its command imports (editing any of them reruns it)."""
    pipeline = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    cli = ROOT / "pantry" / "cli"
    for stage, module in [
        ("generate", "generate"),
        ("generate_eval", "generate"),
        ("train", "train"),
        ("evaluate", "evaluate"),
        ("rollout", "rollout"),
        ("report", "report"),
    ]:
        files = imported_files([cli / "main.py", cli / "app.py", cli / f"{module}.py"])
        assert "pantry/cli/app.py" in files and f"pantry/cli/{module}.py" in files
        deps = [d for d in pipeline[stage]["deps"] if d.startswith("pantry")]
        for relative in sorted(files - {"pantry/__init__.py"}):  # the version string alone
            assert any(relative == d or relative.startswith(d.rstrip("/") + "/") for d in deps), (
                f"stage {stage} imports {relative} but does not depend on it"
            )


def test_pipeline_lists_every_stage_of_the_paper_profile(tmp_path) -> None:
    env = scratch_repo(tmp_path)
    names = {line.split()[0] for line in run([DVC, "stage", "list"], tmp_path, env).stdout.splitlines()}
    profile = yaml.safe_load((ROOT / PROFILE).read_text())
    expected = {"generate", "report"}
    expected |= {f"generate_eval@{n}" for n in profile["eval_objects"]}
    expected |= {
        f"{s}@{m}-{k}" for s in ("train", "evaluate") for m in profile["models"] for k in profile["seeds"]
    }
    expected |= {f"rollout@{p}-{n}" for p in profile["rollout_policies"] for n in profile["rollout_objects"]}
    assert names == expected


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory) -> tuple[Path, dict, str]:
    """The tiny profile reproduced once and committed: (repo, env, first run's log)."""
    path = tmp_path_factory.mktemp("dvc") / "repo"
    path.mkdir()
    env = scratch_repo(path, TINY)
    first = run([DVC, "repro"], path, env).stdout
    git(path, env, "add", "-A")
    git(path, env, "commit", "-qm", "first dataset version")
    return path, env, first


def test_repro_runs_every_stage_then_none(pipeline) -> None:
    path, env, first = pipeline
    assert ran(first) == TINY_STAGES
    again = run([DVC, "repro"], path, env).stdout
    assert ran(again) == set()
    assert run([DVC, "status"], path, env).stdout.strip() == "Data and pipelines are up to date."
    # no Hydra sweep files, no absolute paths inside the outputs
    for folder in ("datasets", "runs", "reports"):
        assert not list((path / folder).rglob("multirun.yaml"))
        for file in (path / folder).rglob("*"):
            # (the report's manifest names its sweep resolved: pantry.outputs tells sweeps apart so)
            if file.suffix in (".json", ".yaml", ".csv", ".md") and file.name != keys.MANIFEST_FILE:
                assert str(path) not in file.read_text(), file


def test_metrics_hold_numbers_and_show_in_history(pipeline) -> None:
    path, env, _ = pipeline
    metrics = sorted((path / "runs").rglob("metrics.json"))
    assert len(metrics) == 3  # train, evaluate, rollout
    for file in metrics:
        assert numbers_only(json.loads(file.read_text())), file
    shown = json.loads(run([DVC, "exp", "show", "--json"], path, env).stdout)
    head = next(row for row in shown if row.get("rev") != "workspace")
    # one metrics file, the report's headline numbers, read from the cache (a DVC output)
    assert set(head["data"]["metrics"]) == {REPORT_METRICS}
    headline = head["data"]["metrics"][REPORT_METRICS]["data"]
    own = {stage: json.loads((path / f"runs/dvc/{stage}/metrics.json").read_text()) for stage in OWN}
    assert headline == {  # one model, seed and count in TINY: the runs' own figures
        "test_accuracy": {"gnn": own["train/gnn_s0"]["test_accuracy"]},
        "accuracy_at_largest_n": {"gnn": pytest.approx(own["eval/gnn_s0"]["accuracy_by_n_objects"]["3"])},
        "rollout_success": {"masked_n3": own["rollout/masked_n3"]["success_rate"]},
    }
    # exp show's columns: the headline numbers, the params and one per dep, no per-run metric
    (columns, *_) = csv.reader(io.StringIO(run([DVC, "exp", "show", "--csv"], path, env).stdout))
    assert not [c for c in columns if c.startswith("runs/") and "metrics" in c]
    assert {"test_accuracy.gnn", "rollout_success.masked_n3", "pantry", "runs/dvc/train"} <= set(columns)
    # a run's own metrics.json is still a DVC output that `dvc metrics show` reads by path
    listed = json.loads(
        run([DVC, "metrics", "show", "--json", f"runs/dvc/{OWN[0]}/metrics.json"], path, env).stdout
    )
    assert listed[""]["data"][f"runs/dvc/{OWN[0]}/metrics.json"]["data"] == own[OWN[0]]
    plots = json.loads(run([DVC, "plots", "show", "--json"], path, env).stdout)["data"]
    for name in (
        "runs/dvc/train/gnn_s0/accuracy_per_epoch.csv",
        "runs/dvc/eval/gnn_s0/accuracy_per_object_count.csv",
        "zero-shot accuracy per object count",
        "rollout success per object count",
    ):
        values = plots[name][0]["content"]["data"]["values"]
        assert values, name
    epochs = plots["runs/dvc/train/gnn_s0/accuracy_per_epoch.csv"][0]["content"]["data"]["values"]
    assert [int(v["epoch"]) for v in epochs] == [0, 1, 2]


def test_a_world_value_makes_a_new_dataset_version_and_the_old_one_comes_back(pipeline) -> None:
    path, env, _ = pipeline
    old = digests(path / "datasets")
    world = yaml.safe_load((path / WORLD).read_text())
    world["p_stack"] = 0.6  # one world value
    (path / WORLD).write_text(yaml.safe_dump(world, sort_keys=False))
    changed = run([DVC, "repro"], path, env).stdout
    # generate and everything downstream of it: here that is every stage
    assert ran(changed) == TINY_STAGES
    assert digests(path / "datasets") != old
    diff = json.loads(run([DVC, "metrics", "diff", "--json"], path, env).stdout)
    train = diff[REPORT_METRICS]["test_accuracy.gnn"]
    assert isinstance(train["old"], float) and isinstance(train["new"], float)
    # the committed version, listed and fetched beside the workspace without touching it
    listed = run([DVC, "ls", ".", "datasets/dvc/train", "--rev", "HEAD", "--dvc-only", "-R"], path, env)
    assert set(listed.stdout.split()) >= {keys.NODES_FILE, keys.GRAPHS_FILE}
    run(
        [DVC, "get", ".", "datasets/dvc/train", "--rev", "HEAD", "-o", str(path.parent / "train-v1")],
        path,
        env,
    )
    fetched = digests(path.parent / "train-v1")
    assert fetched == {k.removeprefix("dvc/train/"): v for k, v in old.items() if k.startswith("dvc/train/")}
    # back to the first version: dvc.lock from git, the data from DVC's cache
    git(path, env, "checkout", "HEAD", "--", "dvc.lock", WORLD)
    run([DVC, "checkout"], path, env)
    assert digests(path / "datasets") == old
    assert run([DVC, "status"], path, env).stdout.strip() == "Data and pipelines are up to date."


def test_push_wipe_pull_leaves_nothing_to_rerun(pipeline, tmp_path) -> None:
    path, env, _ = pipeline
    run([DVC, "checkout"], path, env)
    before = digests(path / "runs")
    run([DVC, "remote", "add", "-f", "-d", "shared", str(tmp_path / "remote")], path, env)
    run([DVC, "push"], path, env)
    for folder in ("datasets", "runs", "reports"):
        shutil.rmtree(path / folder)
    shutil.rmtree(path / ".dvc" / "cache")
    run([DVC, "pull"], path, env)
    assert digests(path / "runs") == before
    assert run([DVC, "status"], path, env).stdout.strip() == "Data and pipelines are up to date."
    assert ran(run([DVC, "repro"], path, env).stdout) == set()


def test_an_experiment_on_the_evaluation_sets_reruns_no_training(pipeline) -> None:
    """`dvc exp run -S` on an evaluation-only value: new eval sets and scores, the same runs."""
    path, env, _ = pipeline
    run([DVC, "checkout"], path, env)
    result = run([DVC, "exp", "run", "-S", f"{PROFILE}:eval_graphs=10", "-n", "eval10"], path, env)
    assert ran(result.stdout) == {"generate_eval@3", "evaluate@gnn-0", "report"}
    shown = json.loads(run([DVC, "exp", "show", "--json"], path, env).stdout)
    experiments = [
        exp for row in shown for exp in row.get("experiments") or [] if exp.get("name") == "eval10"
    ]
    (experiment,) = experiments
    (revision,) = experiment["revs"]
    data = revision["data"]
    assert data["params"][PROFILE]["data"]["eval_graphs"] == 10
    evaluation = json.loads((path / "runs/dvc/eval/gnn_s0/metrics.json").read_text())
    headline = data["metrics"][REPORT_METRICS]["data"]
    assert headline["accuracy_at_largest_n"]["gnn"] == pytest.approx(evaluation["accuracy_by_n_objects"]["3"])
    made = json.loads((path / "runs/dvc/eval/gnn_s0/provenance.json").read_text())
    assert made["experiment"] == "eval10"
    run([DVC, "exp", "remove", "eval10"], path, env)
    git(path, env, "checkout", "HEAD", "--", PROFILE)
    run([DVC, "checkout"], path, env)


# Runs the scripts of a `dvc plots show` page in node, in order, with the few DOM stand-ins
# vega-embed touches; each plot's vegaEmbed call renders its spec with vega's headless SVG
# renderer. Prints one SVG per plot as JSON.
RENDER_JS = r"""
const fs = require('fs'), vm = require('vm');
const stub = () => new Proxy({style: {}, classList: {add() {}, remove() {}, contains() { return false; }}},
  {get(t, k) { return k in t ? t[k] : k === 'then' ? undefined : () => stub(); }});
globalThis.window = globalThis;
Object.assign(globalThis, {ShadowRoot: class {}, HTMLElement: class {}, Element: class {}, Node: class {}});
globalThis.document = new Proxy({getElementById: () => null, head: stub(), body: stub()},
  {get(t, k) { return k in t ? t[k] : () => stub(); }});
globalThis.addEventListener = globalThis.removeEventListener = () => {};
const scripts = JSON.parse(fs.readFileSync(process.argv[2], 'utf8'));
const rendered = [];
vm.runInThisContext(scripts[0]);  // the page's own vega, vega-lite and vega-embed
const embed = window.vegaEmbed;
window.vegaEmbed = (el, spec) => rendered.push(
  embed(stub(), spec, {actions: false, renderer: 'none'}).then(r => r.view.toSVG()));
for (const code of scripts.slice(1)) vm.runInThisContext(code);
Promise.all(rendered).then(svgs => console.log(JSON.stringify(svgs)));
"""


def test_the_plots_page_needs_no_network(pipeline, tmp_path) -> None:
    """`dvc plots show` writes a page whose scripts are all inline (no CDN), and those scripts
    alone draw every plot: run in node, each plot's vegaEmbed call renders an SVG with its line."""
    path, env, _ = pipeline
    run([DVC, "checkout"], path, env)
    run([DVC, "plots", "show", "-o", str(tmp_path / "page")], path, env)
    page = (tmp_path / "page" / "index.html").read_text()
    tags = re.findall(r"<script\b([^>]*)>(.*?)</script>", page, flags=re.S)
    assert tags and not any("src" in attributes for attributes, _ in tags)
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", page)  # nothing fetched from anywhere
    assert "cdn.jsdelivr" not in page and "window.vegaEmbed=" in tags[0][1]
    plots = re.findall(r"vegaEmbed\('#([^']+)'", page)
    assert len(plots) == len(tags) - 1 == 4  # accuracy per epoch, per object count, the report's two
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: the page's scripts were checked, not run")
    (tmp_path / "scripts.json").write_text(json.dumps([code for _, code in tags]))
    (tmp_path / "render.js").write_text(RENDER_JS)
    result = run([node, str(tmp_path / "render.js"), str(tmp_path / "scripts.json")], tmp_path, env)
    svgs = json.loads(result.stdout)
    assert len(svgs) == 4
    for svg in svgs:  # each draws a line mark and its points
        assert svg.startswith("<svg") and 'aria-roledescription="line mark" d="M' in svg
        assert 'aria-roledescription="circle"' in svg
    titles = " ".join(svgs)
    for label in ("epoch", "objects in the scene", "success rate"):
        assert label in titles, label
    # accuracy per epoch is drawn from the run's own test accuracy: one vertex per epoch, the
    # height an affine function of the value (falling as it rises), and the last point labelled
    (curve,) = [svg for svg in svgs if "epoch: " in svg]
    with open(path / "runs/dvc/train/gnn_s0/accuracy_per_epoch.csv") as handle:
        values = [float(r["test_accuracy"]) for r in csv.DictReader(handle)]
    (*_, line) = re.findall(r'aria-roledescription="line mark" d="M([^"]+)"', curve)
    xs, ys = zip(*(map(float, vertex.split(",")) for vertex in line.split("L")))
    assert len(values) == len(xs) == 3 and xs[0] < xs[1] < xs[2]
    scale = (ys[0] - ys[1]) / (values[1] - values[0])
    assert scale > 0 and ys[1] - ys[2] == pytest.approx(scale * (values[2] - values[1]))
    (last,) = re.findall(
        r'aria-label="epoch: 2; accuracy: ([\d.]+);[^"]*"[^>]*aria-roledescription="circle"', curve
    )
    assert float(last) == pytest.approx(values[2], abs=1e-9)
