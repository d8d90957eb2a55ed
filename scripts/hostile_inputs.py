"""Try pantry as a hostile user would, and count what holds.

    .venv/bin/python scripts/hostile_inputs.py              (a few minutes on 2 cores)
    .venv/bin/python scripts/hostile_inputs.py --edges-only (issue 22's table alone)

Prints, per category, how many bad inputs ended in exactly one line
`pantry <stage>: error: ...` with a non-zero exit and no traceback; how many
in-process kills at each rename point of each stage left a reader the old or
the new output whole; and how many user files were lost or changed when a
stage was pointed at a folder of them (with and without overwrite=true).
Every stage runs in-process (`pantry.cli.main.main`), in a temporary folder.

The edge cases of issue 22 (`edge_cases`) run each as its own `pantry` process (a
segfault or a file-size limit must not take this script down) and are tabled per
category: tried, one line (the bad input refused in one line, or the valid use done),
traceback (or a crash, or several lines), accepted (a bad input that exited 0, or a
valid use refused), files lost (user files or an old output changed or gone) and
leftovers (pantry's temporaries left beside OUT). Run it on any commit: it only uses
the command line and `pantry.keys`.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import pickle
import resource
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pantry import keys, outputs  # noqa: E402
from pantry.cli.main import main  # noqa: E402

FAILURES: list[str] = []
HARMLESS: list[str] = []  # damage that loses nothing (reported, not counted as bad input)


def attempt(argv: list[str]) -> bool:
    """True when `pantry argv` fails with exactly one `pantry <stage>: error:` line."""
    err, out = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            rc = main(argv)
    except SystemExit as exit_:
        rc = exit_.code
    except BaseException as exc:  # noqa: BLE001 - a traceback is exactly what we count
        FAILURES.append(f"{' '.join(argv)[:120]} -> traceback {type(exc).__name__}: {str(exc)[:100]}")
        return False
    lines = [
        line for line in err.getvalue().splitlines() if line.strip() and not line.startswith("pantry: note:")
    ]
    ok = rc not in (0, None) and len(lines) == 1 and lines[0].startswith(f"pantry {argv[0]}: error:")
    if not ok:
        FAILURES.append(f"{' '.join(argv)[:120]} -> rc {rc}, stderr {lines[:2]}")
    return ok


def succeeds(argv: list[str]) -> None:
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert main(argv) == 0, argv


def count(name: str, results: list[bool]) -> tuple[int, int]:
    print(f"{name:<34} {sum(results):>4} of {len(results):>4} end in a one-line error")
    return sum(results), len(results)


BAD_VALUES = {
    "generate": [
        "n_objects=0", "n_objects=-3", "n_objects=100000", "n_graphs=0", "n_graphs=-1", "n_graphs=1000000000000",
        "n_graphs=1e12", "n_graphs=abc", "seed=-1", "seed=1.5", "out=", "max_drop_fraction=2",
        "max_drop_fraction=nan", "world.width=0", "world.width=-1", "world.width=inf", "world.depth=nan",
        "world.staging_depth=-0.1", "world.min_gap=-1", "world.p_stack=1.5", "world.p_stack=nan",
        "world.max_levels=0", "world.max_attempts=0", "world/objects=nope", "expert.grid_step=0",
        "expert.grid_step=-1", "expert.grid_step=1e-9", "expert.grid_step=inf", "expert.intermediate=magic",
        "nokey=1", "world.objects.box=[1,2]", "world.objects.box=[0.1,0.1,-1]", "world.objects.box=[5,5,0.1]",
        "progress=maybe",
    ],
    "train": [
        "lr=0", "lr=-1", "lr=inf", "lr=nan", "epochs=0", "epochs=100000000", "batch_size=0", "seed=-1",
        "split=banana", "train_fraction=0", "train_fraction=1.5", "test_fraction=-0.1",
        "train_fraction=0.9 test_fraction=0.5", "rerun=sometimes", "threads=0", "out=", "data=",
        "data=[]", "model=transformer", "model.hidden=0", "model.hidden=1000000", "model.layers=0",
        "model.layers=1000", "model.aggr=median", "model=gnn model.aggr=max", "evaluate.n_objects=[0]",
        "evaluate.n_objects=[5000]", "evaluate.n_graphs=0", "evaluate.n_graphs=100000000", "evaluate.seed=-1",
        "evaluate.data_root=", "resume=perhaps",
    ],
    "evaluate": [
        "n_objects=[]", "n_objects=[0]", "n_objects=[5000]", "n_graphs=0", "n_graphs=1000000000", "seed=-5",
        "threads=0", "out=", "data_root=", "run=",
    ],
    "rollout": [
        "episodes=0", "episodes=100000000000000000000", "n_objects=0", "n_objects=5000", "seed=-1",
        "step_budget_factor=0", "max_skip_fraction=1", "max_skip_fraction=nan", "threads=0", "out=",
        "policy=oracle", "policy=model", "expert.grid_step=1e-9", "world.width=nan",
    ],
    "report": ["sweep=", "out="],
    "reproduce": [
        "train_graphs=5", "train_graphs=1000000000000", "eval_graphs=0", "eval_objects=[0]",
        "eval_objects=[1,5000]", "rollout_objects=[0]", "rollout_episodes=0", "rollout_episodes=10000000000",
        "seeds=0", "seeds=100000", "epochs=0", "lr=-1", "lr=inf", "batch_size=0", "split=banana",
        "models=[gnn,transformer]", "rollout_policies=[oracle]", "rollout_model=mlp models=[gnn]",
        "eval_seed=0 train_seed=0", "train_seed=-1", "jobs=0", "out=", "data_root=", "expert.grid_step=1e-9",
    ],
}  # fmt: skip


def bad_values(work: Path) -> list[bool]:
    os.chdir(work)
    results = []
    for stage, values in BAD_VALUES.items():
        for value in values:
            # a progress= case is its own last word (a later progress=false would override it)
            quiet = [] if value.startswith("progress=") else ["progress=false"]
            results.append(attempt([stage, *value.split(" "), *quiet]))
    return results


def _edit_table(ds: Path, name: str, edit: Callable[[pa.Table], pa.Table]) -> None:
    table = pq.read_table(ds / name)
    pq.write_table(edit(table).replace_schema_metadata(table.schema.metadata), ds / name)
    info = json.loads((ds / keys.INFO_FILE).read_text())
    info["sha256"][name] = hashlib.sha256((ds / name).read_bytes()).hexdigest()
    (ds / keys.INFO_FILE).write_text(json.dumps(info))


def _set(column: str, value) -> Callable[[pa.Table], pa.Table]:
    def edit(table: pa.Table) -> pa.Table:
        i = table.column_names.index(column)
        values = table.column(column).to_numpy().copy()
        values[0] = value
        return table.set_column(i, table.schema.field(i), pa.array(values, table.schema.field(i).type))

    return edit


def _flip(path: Path, fraction: float) -> None:
    data = bytearray(path.read_bytes())
    data[int(len(data) * fraction)] ^= 0x5A
    path.write_bytes(bytes(data))


def corrupt_datasets(work: Path, good: Path) -> list[bool]:
    spoilers: list[Callable[[Path], None]] = [
        *(lambda d, f=f: _flip(d / keys.NODES_FILE, f) for f in (0.1, 0.3, 0.5, 0.7, 0.9)),
        *(lambda d, f=f: _flip(d / keys.GRAPHS_FILE, f) for f in (0.2, 0.5, 0.8)),
        lambda d: (d / keys.NODES_FILE).write_bytes((d / keys.NODES_FILE).read_bytes()[:100]),
        lambda d: (d / keys.NODES_FILE).write_bytes(b""),
        lambda d: (d / keys.GRAPHS_FILE).unlink(),
        lambda d: (d / keys.INFO_FILE).write_text("{not json"),
        lambda d: (d / keys.INFO_FILE).write_text("[]"),
        lambda d: (d / keys.INFO_FILE).write_text(json.dumps({"schema_version": 99})),
        lambda d: (d / keys.INFO_FILE).unlink(),
        lambda d: _edit_table(d, keys.NODES_FILE, _set(keys.POS[0], np.nan)),
        lambda d: _edit_table(d, keys.NODES_FILE, _set(keys.GOAL[1], np.inf)),
        lambda d: _edit_table(d, keys.NODES_FILE, _set(keys.SIZE[2], -0.1)),
        lambda d: _edit_table(d, keys.NODES_FILE, _set(keys.LABEL, 7)),
        lambda d: _edit_table(d, keys.NODES_FILE, _set(keys.GRAPH_ID, 999)),
        lambda d: _edit_table(d, keys.NODES_FILE, _set(keys.NODE, 9)),
        lambda d: _edit_table(d, keys.GRAPHS_FILE, _set(keys.ACTION_KIND, 9)),
        lambda d: _edit_table(d, keys.GRAPHS_FILE, _set(keys.ACTION_NODE, 50)),
        lambda d: _edit_table(d, keys.GRAPHS_FILE, _set(keys.DEST[0], np.nan)),
        lambda d: _edit_table(d, keys.GRAPHS_FILE, _set(keys.N_OBJECTS, 0)),
        lambda d: _edit_table(d, keys.GRAPHS_FILE, lambda t: t.slice(0, 0)),
        lambda d: _edit_table(d, keys.GRAPHS_FILE, lambda t: t.slice(0, 10)),
        lambda d: _edit_table(d, keys.NODES_FILE, lambda t: t.drop_columns([keys.LABEL])),
        lambda d: (shutil.rmtree(d), d.mkdir()),
        lambda d: (shutil.rmtree(d), d.write_text("a file")),
        lambda d: shutil.rmtree(d),
    ]
    results = []
    for i, spoil in enumerate(spoilers):
        ds = work / f"bad_ds{i}"
        shutil.copytree(good, ds)
        spoil(ds)
        results.append(
            attempt(["train", f"data={ds}", f"out={work / f'bad_ds_run{i}'}", "epochs=1", "progress=false"])
        )
    return results


class _Hostile:
    """A pickle that would create a file if it were ever unpickled."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.write_text, (self.marker, "pwned"))


def bad_checkpoints(work: Path, good_run: Path) -> tuple[list[bool], bool]:
    from pantry.train.checkpoint import load_checkpoint, save_checkpoint

    marker = work / "PWNED"
    payload = load_checkpoint(good_run)

    def rewrite(spoil):
        def apply(run: Path) -> None:
            p = _copy({k: v for k, v in payload.items() if k != "format"})
            spoil(p)
            save_checkpoint(run / keys.CHECKPOINT_FILE, p)

        return apply

    spoilers = [
        lambda r: (r / keys.CHECKPOINT_FILE).write_bytes(b"not a checkpoint"),
        lambda r: (r / keys.CHECKPOINT_FILE).write_bytes((r / keys.CHECKPOINT_FILE).read_bytes()[:200]),
        lambda r: (r / keys.CHECKPOINT_FILE).write_bytes(b""),
        lambda r: torch.save({"weights": torch.zeros(3)}, r / keys.CHECKPOINT_FILE),
        lambda r: (r / keys.CHECKPOINT_FILE).write_bytes(pickle.dumps(_Hostile(marker))),
        lambda r: torch.save({"format": "pantry-checkpoint-1", "x": _Hostile(marker)}, r / keys.CHECKPOINT_FILE),
        rewrite(lambda p: p.pop("config")),
        rewrite(lambda p: p["config"].pop("model")),
        rewrite(lambda p: p["config"]["model"].update(name="transformer")),
        rewrite(lambda p: p["config"]["model"].update(hidden=-4)),
        rewrite(lambda p: next(iter(p["model"].values())).fill_(float("nan"))),
        rewrite(lambda p: p["model"].update({k: torch.zeros(2, 2) for k in list(p["model"])[:1]})),
        rewrite(lambda p: p["model"].pop(next(iter(p["model"])))),
        rewrite(lambda p: p.update(model=[1, 2, 3])),
        lambda r: (r / keys.CHECKPOINT_FILE).unlink(),
        lambda r: (r / keys.MANIFEST_FILE).unlink(),
        lambda r: (r / keys.MANIFEST_FILE).write_text("{}"),
        lambda r: (r / keys.MANIFEST_FILE).write_text(json.dumps({"format": "pantry-output-1", "stage": "generate", "files": []})),
        lambda r: (shutil.rmtree(r), r.mkdir()),
        lambda r: shutil.rmtree(r),
    ]  # fmt: skip
    results = []
    for i, spoil in enumerate(spoilers):
        run = work / f"bad_run{i}"
        shutil.copytree(good_run, run)
        spoil(run)
        argv = ["evaluate", f"run={run}", "n_objects=[2]", "n_graphs=5", f"data_root={work / 'eval'}"]
        results.append(attempt([*argv, f"out={work / f'bad_eval{i}'}", "progress=false"]))
        results.append(attempt(["rollout", f"run={run}", "policy=model", "n_objects=5", "episodes=1",
                                f"out={work / f'bad_roll{i}'}", "progress=false"]))  # fmt: skip
    return results, marker.exists()


def _copy(obj):
    if isinstance(obj, dict):
        return {k: _copy(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_copy(v) for v in obj]
    if isinstance(obj, torch.Tensor):
        return obj.clone()
    return obj


def bad_mcaps(work: Path, good: Path) -> list[bool]:
    data = good.read_bytes()
    spoilers: list[Callable[[Path], None]] = [
        *(lambda p, f=f: _flip(p, f) for f in (0.2, 0.35, 0.5, 0.65, 0.8)),
        lambda p: p.write_bytes(b""),
        lambda p: p.write_bytes(b"garbage" * 100),
        lambda p: p.write_bytes(data[:5]),
        lambda p: p.write_bytes(data[:40]),
        lambda p: (p.unlink(), p.mkdir()),
        lambda p: p.unlink(),
    ]
    from pantry.errors import PantryError
    from pantry.rollout.logs.rollout_log import read_rollout_log

    whole = len(read_rollout_log(good).episodes)
    results = []
    for i, spoil in enumerate(spoilers):
        path = work / f"bad{i}.mcap"
        path.write_bytes(data)
        spoil(path)
        try:  # a flip inside an index record that no reader needs leaves every episode readable
            if path.is_file() and len(read_rollout_log(path).episodes) == whole:
                HARMLESS.append(f"{path.name}: every episode still reads whole")
                continue
        except PantryError:
            pass
        results.append(attempt(["replay", str(path), "--save", str(work / f"bad{i}.rrd")]))
    (work / "a_folder.rrd").mkdir()
    results.append(attempt(["replay", str(good), "--save", str(work / "a_folder.rrd")]))
    return results


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def user_folders(work: Path, good_data: Path, good_run: Path) -> tuple[int, int, int]:
    """(user files put in harm's way, lost or changed, attempts refused)."""
    at_risk = lost = refused = 0
    commands = {
        "generate": ["generate", "n_graphs=8"],
        "train": ["train", f"data={good_data}", "epochs=1"],
        "evaluate": [
            "evaluate",
            f"run={good_run}",
            "n_objects=[2]",
            "n_graphs=5",
            f"data_root={work / 'eval'}",
        ],
        "rollout": ["rollout", "n_objects=3", "episodes=1"],
        "report": ["report", f"sweep={good_run.parent}"],
    }
    for stage, argv in commands.items():
        for overwrite in ("false", "true"):
            home = work / f"home_{stage}_{overwrite}"
            home.mkdir()
            (home / "thesis.tex").write_text("years of work\n")
            (home / ".bashrc").write_text("alias ll='ls -l'\n")
            (home / "info.json").write_text('{"schema_version": 2, "sha256": {}}\n')
            (home / "config.yaml").write_text("mine: true\n")
            (home / "metrics.json").write_text('{"epochs": 3}\n')
            (home / "projects").mkdir()
            (home / "projects" / "main.py").write_text("print('hi')\n")
            before = _snapshot(home)
            refused += attempt([*argv, f"out={home}", f"overwrite={overwrite}", "progress=false"])
            after = _snapshot(home)
            at_risk += len(before)
            lost += sum(after.get(name) != content for name, content in before.items())
    return at_risk, lost, refused


def kills(work: Path) -> tuple[int, int]:
    """(kills survived, kills injected): every stage at every rename point, both swap kinds."""
    sys.path.insert(0, str(ROOT))
    from tests.test_outputs import POINTS, STAGES

    class Killed(BaseException):
        pass

    base = work / "kill_base"
    base.mkdir()
    succeeds(["generate", "n_graphs=60", "seed=3", f"out={base / 'data'}", "progress=false"])
    succeeds(["train", f"data={base / 'data'}", f"out={base / 'run'}", "epochs=1", "progress=false"])
    survived = total = 0
    for stage, (make, read) in STAGES.items():
        out = work / f"kill_{stage}" / "out"
        with contextlib.redirect_stderr(io.StringIO()):
            make(base, out, 0)
            for exchange, point in POINTS:
                before = read(base, out)
                outputs.use_exchange = exchange

                def hook(at: str, point: str = point) -> None:
                    if at == point:
                        raise Killed(at)

                outputs.kill_hook = hook
                total += 1
                try:
                    make(base, out, 1 - before)
                except Killed:
                    pass
                finally:
                    outputs.kill_hook = None
                try:
                    whole = read(base, out) in (before, 1 - before)
                    make(base, out, 1 - read(base, out))  # the next run settles it
                    leftovers = [p for p in out.parent.iterdir() if p.name.startswith(".")]
                    survived += whole and not leftovers
                except Exception as exc:  # noqa: BLE001
                    FAILURES.append(f"kill {stage} at {point}: {type(exc).__name__}: {exc}")
        outputs.use_exchange = True
    return survived, total


# --- issue 22: the edges, each in a process of its own ------------------------------------

PANTRY_MAIN = "import sys; sys.path.insert(0, sys.argv[1]); from pantry.cli.main import main; sys.exit(main(sys.argv[2:]))"
TABLE: dict[str, list[int]] = {}  # category -> [tried, one line, traceback, accepted, files lost, leftovers]
EDGE_NOTES: list[str] = []


def pantry_process(argv: list[str], cwd: Path, fsize: int | None = None, timeout: float = 600):
    """(returncode, stderr lines that are not notes) of `pantry argv` in a fresh process."""

    def limit() -> None:
        if fsize is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    env = {**os.environ, "RERUN_ANALYTICS": "0", "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-c", PANTRY_MAIN, str(ROOT), *argv],
        cwd=cwd, capture_output=True, text=True, timeout=timeout, preexec_fn=limit, env=env,
    )  # fmt: skip
    lines = [ln for ln in done.stderr.splitlines() if ln.strip() and not ln.startswith("pantry: note:")]
    return done.returncode, lines


def _files(folder: Path) -> dict[str, bytes]:
    if folder.is_symlink():
        return {"<symlink>": os.readlink(folder).encode()}
    if folder.is_file():
        return {"<file>": folder.read_bytes()}
    if not folder.is_dir():
        return {}
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def edge(
    category: str,
    name: str,
    argv: list[str],
    cwd: Path,
    *,
    works: bool = False,
    keep: tuple[Path, ...] = (),
    fsize: int | None = None,
    then: Callable[[], bool] | None = None,
    beside: Path | None = None,
) -> None:
    """Run one case and add it to `category`'s row.

    works: a valid use that must exit 0 (and pass `then`), else a bad input that must end
    in one `pantry <stage>: error:` line. keep: folders whose files must come out unchanged
    (a user's files, an old output). beside: OUT, whose hidden siblings must be gone after.
    """
    row = TABLE.setdefault(category, [0, 0, 0, 0, 0, 0])
    before = [_files(k) for k in keep]
    try:
        rc, lines = pantry_process(argv, cwd, fsize)
    except subprocess.TimeoutExpired:
        rc, lines = -9, ["timed out"]
    crashed = rc < 0 or any("Traceback" in ln for ln in lines) or rc not in (0, 1, 2)
    one_line = len(lines) == 1 and lines[0].startswith(f"pantry {argv[0]}: error:")
    row[0] += 1
    ok_extra = then() if then is not None else True
    if works:
        good = rc == 0 and ok_extra
        verdict = 1 if good else 2 if crashed else 3
    else:
        verdict = 2 if crashed or (rc != 0 and not one_line) else 3 if rc == 0 else 1
        if verdict == 1 and not ok_extra:
            verdict = 3
    row[verdict] += 1
    lost = 0
    for k, was in zip(keep, before):
        now = _files(k)
        lost += sum(now.get(f) != content for f, content in was.items())
    row[4] += lost
    left = []
    if beside is not None and beside.parent.is_dir():
        stem = beside.name
        left = [p.name for p in beside.parent.iterdir() if p.name.startswith(f".{stem}.pantry-")]
    row[5] += len(left)
    if verdict != 1 or lost or left:
        what = {1: "ok", 2: "traceback", 3: "accepted" if not works else "refused"}[verdict]
        first = lines[-1][:150] if lines else ""
        EDGE_NOTES.append(f"[{category}] {name}: {what}, rc {rc}, lost {lost}, leftovers {left}: {first}")


def _mcap_spoils(good: bytes) -> dict[str, bytes]:
    rng = np.random.default_rng(0)
    return {"empty": b"", "random": rng.bytes(len(good)), "truncated": good[: len(good) // 2]}


def edge_cases(work: Path, good_data: Path, good_run: Path) -> None:
    root = work / "edges"
    root.mkdir()
    data, run = str(good_data), str(good_run)
    ev = ["n_objects=[2]", "n_graphs=5", f"data_root={work / 'eval'}", "progress=false"]

    # bad values that gave tracebacks or crashes
    cat = "bad values, one line each"
    edge(
        cat,
        "train lr=1e300",
        ["train", f"data={data}", "lr=1e300", "epochs=1", f"out={root / 'lr'}", "progress=false"],
        root,
        beside=root / "lr",
    )
    for stage, extra in (
        ("train", [f"data={data}", "epochs=1"]),
        ("evaluate", [f"run={run}", *ev]),
        ("rollout", ["n_objects=3", "episodes=1"]),
    ):
        out = root / f"threads_{stage}"
        edge(
            cat,
            f"{stage} threads=100000",
            [stage, *extra, "threads=100000", f"out={out}", "progress=false"],
            root,
            beside=out,
        )
    edge(
        cat,
        "rollout log_start=huge",
        [
            "rollout",
            "n_objects=3",
            "episodes=1",
            "log_start=99999999999999999999999",
            f"out={root / 'ls'}",
            "progress=false",
        ],
        root,
        beside=root / "ls",
    )
    mcap = work / "roll" / keys.ROLLOUT_MCAP
    edge(cat, "replay --connect garbage", ["replay", str(mcap), "--connect", "garbage://x"], root)
    for stage, extra in (("generate", ["n_graphs=8"]), ("train", [f"data={data}", "epochs=1"])):
        edge(
            cat,
            f"{stage} +foo=1",
            [stage, *extra, "+foo=1", f"out={root / ('foo_' + stage)}", "progress=false"],
            root,
        )
    edge(
        cat,
        "generate world.objects={}",
        ["generate", "n_graphs=8", "world.objects={}", f"out={root / 'noobj'}", "progress=false"],
        root,
    )
    edge(
        cat,
        "train data=[D,D]",
        ["train", f"data=[{data},{data}]", "epochs=1", f"out={root / 'dd'}", "progress=false"],
        root,
    )
    edge(
        cat,
        "evaluate on the run's own training data",
        ["evaluate", f"run={run}", f"data=[{data}]", f"out={root / 'own'}", "progress=false"],
        root,
    )

    # old outputs under a full disk: the old output must stay whole
    cat = "full disk (ulimit -f 20)"
    ds = root / "disk_ds"
    succeeds(["generate", "n_graphs=30", "seed=1", f"out={ds}", "progress=false"])
    edge(
        cat,
        "generate overwrite=true",
        ["generate", "n_graphs=400", "seed=2", "overwrite=true", f"out={ds}", "progress=false"],
        root,
        keep=(ds,),
        fsize=20 * 1024,
        beside=ds,
    )
    roll = root / "disk_roll"
    succeeds(["rollout", "n_objects=3", "episodes=2", f"out={roll}", "progress=false"])
    edge(
        cat,
        "rollout overwrite=true",
        ["rollout", "n_objects=4", "episodes=20", "overwrite=true", f"out={roll}", "progress=false"],
        root,
        keep=(roll,),
        fsize=20 * 1024,
        beside=roll,
    )
    rep = root / "disk_report"
    succeeds(["report", f"sweep={good_run.parent}", f"out={rep}"])
    (root / "other_sweep").mkdir()
    shutil.copytree(good_run, root / "other_sweep" / "r")
    edge(
        cat,
        "report overwrite=true",
        ["report", f"sweep={root / 'other_sweep'}", "overwrite=true", f"out={rep}"],
        root,
        keep=(rep,),
        fsize=20 * 1024,
        beside=rep,
    )

    # bad checkpoints: evaluate, rollout and report each refuse them
    cat = "bad checkpoints (evaluate, rollout, report)"
    from pantry.train.checkpoint import load_checkpoint, save_checkpoint

    payload = load_checkpoint(good_run)
    first = next(iter(payload["model"]))

    def rewritten(edit):
        def apply(path: Path) -> None:
            p = _copy({k: v for k, v in payload.items() if k != "format"})
            edit(p)
            save_checkpoint(path, p)

        return apply

    def half_nan(p):
        t = p["model"][first]
        t.view(-1)[: max(1, t.numel() // 2)] = float("nan")

    spoils = {
        "1% of bytes flipped": lambda f: _flip_share(f, 0.01),
        "50% of bytes flipped": lambda f: _flip_share(f, 0.5),
        "all weights NaN": rewritten(
            lambda p: [t.fill_(float("nan")) for t in p["model"].values() if t.is_floating_point()]
        ),
        "one weight NaN": rewritten(lambda p: p["model"][first].view(-1).__setitem__(0, float("nan"))),
        "half of one tensor NaN": rewritten(half_nan),
        "wrong shape": rewritten(lambda p: p["model"].update({first: torch.zeros(2, 2)})),
        "unknown model": rewritten(lambda p: p["config"]["model"].update(name="transformer")),
    }
    for i, (what, spoil) in enumerate(spoils.items()):
        sweep = root / f"ck_sweep{i}"
        bad = sweep / "run"
        shutil.copytree(good_run, bad)
        spoil(bad / keys.CHECKPOINT_FILE)
        edge(cat, f"evaluate: {what}", ["evaluate", f"run={bad}", *ev, f"out={root / f'ck_ev{i}'}"], root)
        edge(
            cat,
            f"rollout: {what}",
            [
                "rollout",
                f"run={bad}",
                "policy=model",
                "n_objects=3",
                "episodes=1",
                f"out={root / f'ck_ro{i}'}",
                "progress=false",
            ],
            root,
        )
        edge(cat, f"report: {what}", ["report", f"sweep={sweep}", f"out={root / f'ck_rep{i}'}"], root)

    cat = "bad rollouts.mcap (report)"
    good_mcap = mcap.read_bytes()
    for i, (what, blob) in enumerate(_mcap_spoils(good_mcap).items()):
        sweep = root / f"mc_sweep{i}"
        shutil.copytree(good_run, sweep / "run")
        shutil.copytree(work / "roll", sweep / "roll")
        (sweep / "roll" / keys.ROLLOUT_MCAP).write_bytes(blob)
        edge(
            cat,
            f"report: {what} rollouts.mcap",
            ["report", f"sweep={sweep}", f"out={root / f'mc_rep{i}'}"],
            root,
        )

    # user files at the edges: none may be lost
    cat = "user files at the edges"
    for i, names in enumerate(
        (["a.partial-1", "notes.txt"], ["x.pantry-old"], ["y.pantry-staging"], ["z.partial-9"])
    ):
        home = root / f"tmpnames{i}"
        home.mkdir()
        for n in names:
            (home / n).write_text("mine\n")
        edge(
            cat,
            f"generate out= a folder of {names}",
            ["generate", "n_graphs=8", f"out={home}", "overwrite=true", "progress=false"],
            root,
            keep=(home,),
        )
    inside = root / "ds_with_mine"
    succeeds(["generate", "n_graphs=8", f"out={inside}", "progress=false"])
    (inside / "draft.partial-3").write_text("mine\n")
    (inside / "data" / "keep.pantry-old").write_text("mine\n")
    mine = {n: (inside / n).read_bytes() for n in ("draft.partial-3", "data/keep.pantry-old")}
    edge(cat, "user temporaries-named files inside an output, overwrite=true", ["generate", "n_graphs=9", f"out={inside}", "overwrite=true", "progress=false"], root,
         then=lambda: all((inside / n).is_file() and (inside / n).read_bytes() == b for n, b in mine.items()))  # fmt: skip
    for j, info_name in enumerate(("info.json", "meta/info.json")):
        home = root / f"foreign_info{j}"
        (home / "meta").mkdir(parents=True)
        (home / "thesis.tex").write_text("years of work\n")
        digest = hashlib.sha256(b"years of work\n").hexdigest()
        (home / info_name).write_text(json.dumps({"schema_version": 2, "sha256": {"thesis.tex": digest}}))
        edge(
            cat,
            f"a foreign {info_name} naming the user's files",
            ["generate", "n_graphs=8", f"out={home}", "overwrite=true", "progress=false"],
            root,
            keep=(home,),
        )
    shards = root / "shards"
    for k in range(2):
        succeeds(
            [
                "generate",
                "n_graphs=20",
                "block_size=10",
                f"shard={k}",
                "num_shards=2",
                f"out={shards / str(k)}",
                "progress=false",
            ]
        )
    edge(
        cat,
        "merge out= one of its shards",
        ["merge", f"shards=[{shards / '0'},{shards / '1'}]", f"out={shards / '0'}", "overwrite=true"],
        root,
        keep=(shards,),
    )
    target = root / "link_target"
    succeeds(["generate", "n_graphs=8", f"out={target}", "progress=false"])
    link = root / "link"
    link.symlink_to(target)
    edge(
        cat,
        "out= a symlink",
        ["generate", "n_graphs=9", f"out={link}", "overwrite=true", "progress=false"],
        root,
        keep=(link, target),
    )
    for out in (".", "/", "x" * 300):
        edge(
            cat,
            f"out={out[:12]}{'...' if len(out) > 12 else ''}",
            ["generate", "n_graphs=8", f"out={out}", "progress=false"],
            root,
            keep=(root / "tmpnames0",),
        )

    # kills and reruns
    cat = "kills, reruns, stale writers"
    ds = root / "kill_ds"
    succeeds(["generate", "n_graphs=8", f"out={ds}", "progress=false"])
    outputs.use_exchange, hook = False, outputs.kill_hook

    class Killed(BaseException):
        pass

    def at_first(point: str) -> None:
        if point == "moved_aside":
            raise Killed(point)

    outputs.kill_hook = at_first
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            main(["generate", "n_graphs=9", f"out={ds}", "overwrite=true", "progress=false"])
    except Killed:
        pass
    finally:
        outputs.use_exchange, outputs.kill_hook = True, hook
    edge(cat, "rerun after a kill at the two-rename swap's first rename", ["generate", "n_graphs=9", f"out={ds}", "overwrite=true", "progress=false"], root,
         works=True, then=lambda: (ds / keys.MANIFEST_FILE).is_file(), beside=ds)  # fmt: skip
    up = root / "uptodate_ds"
    succeeds(["generate", "n_graphs=8", f"out={up}", "progress=false"])
    (up.parent / f".{up.name}.pantry-old").mkdir()
    (up.parent / f".{up.name}.pantry-old" / keys.MANIFEST_FILE).write_text("{}")
    staged = up.parent / f".{up.name}.pantry-staging"
    shutil.copytree(up, staged)
    edge(
        cat,
        "an up-to-date rerun tidies a kill's staging and old folders",
        ["generate", "n_graphs=8", f"out={up}", "progress=false"],
        root,
        works=True,
        beside=up,
    )
    stale = root / "stale_ds"
    staging = stale.parent / f".{stale.name}.pantry-staging"
    staging.mkdir()
    (staging / ".pantry-owner").write_text(f"{os.getppid()}\n")  # a live pid that is not a pantry writer
    edge(
        cat,
        "a staging folder whose recorded pid is alive but not a writer",
        ["generate", "n_graphs=8", f"out={stale}", "progress=false"],
        root,
        works=True,
        beside=stale,
    )
    edge(
        cat,
        "reproduce overwrite=true is a key",
        ["reproduce", "overwrite=true", "--cfg", "job"],
        root,
        works=True,
    )
    far = root / "elsewhere"
    far.mkdir()
    rel_root = work
    rel_data = os.path.relpath(good_data, rel_root)
    rel_run = rel_root / "rel_sweep" / "rel_run"
    succeeds(["train", f"data={rel_data}", f"out={rel_run}", "epochs=1", "progress=false"])
    edge(
        cat,
        "evaluate a run (relative data path) from another folder",
        [
            "evaluate",
            f"run={rel_run}",
            "n_objects=[2]",
            "n_graphs=5",
            f"data_root={work / 'eval'}",
            f"out={root / 'far_ev'}",
            "progress=false",
        ],
        far,
        works=True,
    )


def _flip_share(path: Path, share: float) -> None:
    data = bytearray(path.read_bytes())
    rng = np.random.default_rng(int(share * 1000))
    for i in rng.choice(len(data), size=max(1, int(len(data) * share)), replace=False):
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))


def print_table() -> None:
    head = f"{'category':<44} {'tried':>5} {'one line':>8} {'traceback':>9} {'accepted':>8} {'files lost':>10} {'leftovers':>9}"
    print(head)
    totals = [0] * 6
    for category, row in TABLE.items():
        print(f"{category:<44} " + " ".join(f"{v:>{w}}" for v, w in zip(row, (5, 8, 9, 8, 10, 9))))
        totals = [a + b for a, b in zip(totals, row)]
    print(f"{'all edge cases':<44} " + " ".join(f"{v:>{w}}" for v, w in zip(totals, (5, 8, 9, 8, 10, 9))))
    for note in EDGE_NOTES:
        print(f"  {note}")


def run() -> int:
    os.environ.setdefault("RERUN_ANALYTICS", "0")
    with tempfile.TemporaryDirectory(prefix="pantry_hostile_") as tmp:
        work = Path(tmp)
        os.chdir(work)
        good_data, good_run = work / "good_data", work / "sweep" / "good_run"
        succeeds(["generate", "n_graphs=60", "seed=5", f"out={good_data}", "progress=false"])
        succeeds(["train", f"data={good_data}", f"out={good_run}", "epochs=1", "progress=false"])
        succeeds(["rollout", "n_objects=3", "episodes=10", f"out={work / 'roll'}", "progress=false"])
        if "--edges-only" in sys.argv:  # issue 22's table alone
            edge_cases(work, good_data, good_run)
            print_table()
            os.chdir(ROOT)
            return 0 if all(row[0] == row[1] and not row[4] and not row[5] for row in TABLE.values()) else 1
        totals = [
            count("bad config values", bad_values(work)),
            count("corrupt or foreign datasets", corrupt_datasets(work, good_data)),
        ]
        ckpt_results, pwned = bad_checkpoints(work, good_run)
        totals.append(count("bad checkpoints / run folders", ckpt_results))
        totals.append(
            count("bad MCAP files / --save targets", bad_mcaps(work, work / "roll" / keys.ROLLOUT_MCAP))
        )
        at_risk, lost, refused = user_folders(work, good_data, good_run)
        print(f"{'user folders refused':<34} {refused:>4} of   10 attempts; user files lost or changed: "
              f"{lost} of {at_risk}")  # fmt: skip
        print(f"{'hostile pickle executed':<34} {'yes' if pwned else 'no':>4}")
        survived, total = kills(work)
        print(f"{'kills at rename points survived':<34} {survived:>4} of {total:>4}")
        edge_cases(work, good_data, good_run)
        ok = sum(t[0] for t in totals)
        n = sum(t[1] for t in totals)
        print(f"{'all bad inputs':<34} {ok:>4} of {n:>4} end in a one-line error")
        print(f"{'MCAP flips that lost nothing':<34} {len(HARMLESS):>4} (not counted above)")
        for failure in FAILURES:
            print(f"  not one line: {failure}")
        print()
        print_table()
        os.chdir(ROOT)
    edge_bad = sum(row[0] - row[1] + row[4] + row[5] for row in TABLE.values())
    return 0 if not FAILURES and not lost and not pwned and not edge_bad else 1


if __name__ == "__main__":
    sys.exit(run())
