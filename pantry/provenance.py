"""Who made an artifact: the command and its overrides, the experiment, the code version.

Every output folder gets a `provenance.json` beside its data (dataset, training
run, evaluation, rollout, report), the rollout log carries the same facts in its
MCAP metadata, and REPORT.md prints them. They live in a file of their own, not
in `info.json`, the checkpoint or `metrics.json`, so that the bytes those hold
stay a function of config and seed alone: a rerun from another commit that
computes the same thing leaves DVC nothing new to rerun downstream.

The command line records its invocation in the environment (`PANTRY_INVOCATION`),
so that worker processes (pool, joblib, submitit, Ray) report the command that
started them. No clock and no host name: the same invocation on the same code
writes the same bytes.
"""

from __future__ import annotations

import functools
import json
import os
import subprocess
from pathlib import Path

from pantry import __version__, keys

INVOCATION_ENV = "PANTRY_INVOCATION"
DVC_EXPERIMENT_ENV = "DVC_EXP_NAME"  # set by `dvc exp run` in the stages it runs
# What the code is: a change here makes the checkout dirty; outputs (ignored) and dvc.lock do not.
CODE_PATHS = ("pantry", "conf", "pyproject.toml", "dvc.yaml")


def record_invocation(stage: str, overrides: list[str]) -> None:
    """Remember `pantry <stage> <overrides>` for every artifact this process and its workers write."""
    os.environ[INVOCATION_ENV] = json.dumps({"stage": stage, "overrides": list(overrides)})


def invocation() -> dict:
    """The recorded command: {'stage': ..., 'overrides': [...]}, or empty values when called as a library."""
    try:
        value = json.loads(os.environ.get(INVOCATION_ENV, ""))
        return {"stage": str(value["stage"]), "overrides": [str(o) for o in value["overrides"]]}
    except (ValueError, KeyError, TypeError):
        return {"stage": "", "overrides": []}


def experiment_name(overrides: list[str]) -> str:
    """The experiment: DVC's name under `dvc exp run`, else the `experiment=` overlay, else ''."""
    if os.environ.get(DVC_EXPERIMENT_ENV):
        return os.environ[DVC_EXPERIMENT_ENV]
    for override in overrides:
        key, _, value = override.lstrip("+~").partition("=")
        if key == "experiment":
            return value
    return ""


@functools.cache
def _checkout() -> Path | None:
    """The git work tree pantry's code runs from, or None (an installed wheel, no git)."""
    source = Path(__file__).resolve().parent.parent
    try:
        top = subprocess.run(
            ["git", "-C", str(source), "rev-parse", "--show-toplevel"],
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    if top.returncode != 0:
        return None
    return Path(top.stdout.strip())


def git_state() -> dict:
    """{'git_commit': sha or None, 'git_dirty': bool or None} of the code that runs.

    Asked of git once per process: the code that runs is what the process imported,
    and a stage writes provenance for every artifact (ten seeds: ten runs' worth).
    """
    return dict(_git_state())


@functools.cache
def _git_state() -> dict:
    root = _checkout()
    if root is None:
        return {"git_commit": None, "git_dirty": None}
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10
        )
        status = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no", "--", *CODE_PATHS],
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return {"git_commit": None, "git_dirty": None}
    if head.returncode != 0:  # a fresh repository with no commit yet
        return {"git_commit": None, "git_dirty": True}
    return {"git_commit": head.stdout.strip(), "git_dirty": bool(status.stdout.strip())}


def provenance(inputs: dict | None = None) -> dict:
    """The facts every artifact records about the process that wrote it, and what it read.

    `inputs` names what the artifact was computed from (a run, checkpoint and dataset
    hashes): a stage reads it back to tell whether an existing output is still current.
    """
    called = invocation()
    command = " ".join(["pantry", called["stage"], *called["overrides"]]).strip() if called["stage"] else ""
    return {
        "command": command,
        "stage": called["stage"],
        "overrides": called["overrides"],
        "experiment": experiment_name(called["overrides"]),
        "pantry_version": __version__,
        **git_state(),
        "inputs": inputs or {},
    }


def provenance_json(inputs: dict | None = None) -> str:
    """provenance(inputs) as the text of `provenance.json`."""
    return json.dumps(provenance(inputs), indent=2, sort_keys=True) + "\n"


def write_provenance(folder: str | Path, inputs: dict | None = None) -> Path:
    """Write `folder/provenance.json` atomically."""
    from pantry.atomic import write_text

    return write_text(Path(folder) / keys.PROVENANCE_FILE, provenance_json(inputs))


def read_provenance(folder: str | Path) -> dict:
    """`folder/provenance.json`, or {} where there is none (outputs of older versions)."""
    try:
        value = json.loads((Path(folder) / keys.PROVENANCE_FILE).read_text())
    except (OSError, ValueError):
        return {}
    return value if isinstance(value, dict) else {}
