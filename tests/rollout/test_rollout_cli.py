"""`pantry rollout` on the command line: one line out, sweeps, one-line errors."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

import pantry
from pantry import keys
from tests import warm

ROOT = Path(__file__).resolve().parents[2]


def pantry_rollout(*args: str) -> subprocess.CompletedProcess:
    return warm.pantry("rollout", *args)


def test_a_rollout_prints_where_it_wrote_and_its_numbers(tmp_path: Path) -> None:
    result = pantry_rollout("policy=expert", "n_objects=3", "episodes=3", f"out={tmp_path}", "progress=false")
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines() == [
        f"wrote {tmp_path}: policy expert, 3 episodes of 3 objects: success 100.0%, steps/expert 1.000, "
        "illegal moves 0.0% of steps (0 scenes skipped)"
    ]
    assert {p.name for p in tmp_path.iterdir()} == {
        keys.ROLLOUT_MCAP,
        keys.EPISODES_FILE,
        keys.METRICS_JSON,
        keys.MANIFEST_FILE,
        keys.PROVENANCE_FILE,
    }
    made = json.loads((tmp_path / keys.PROVENANCE_FILE).read_text())
    assert made["stage"] == "rollout" and "policy=expert" in made["overrides"]
    assert made["inputs"]["policy"] == "expert" and made["pantry_version"] == pantry.__version__


def test_a_sweep_over_policies_and_object_counts(tmp_path: Path) -> None:
    result = pantry_rollout(
        "-m",
        "policy=expert,random",
        "n_objects=2,4",
        "episodes=2",
        "progress=false",
        f"out={tmp_path}/${{policy.name}}_n${{n_objects}}",
    )
    assert result.returncode == 0, result.stderr
    for policy in ("expert", "random"):
        for n in (2, 4):
            metrics = json.loads((tmp_path / f"{policy}_n{n}" / keys.METRICS_JSON).read_text())
            made = json.loads((tmp_path / f"{policy}_n{n}" / keys.PROVENANCE_FILE).read_text())
            assert (made["inputs"]["policy"], made["inputs"]["n_objects"], metrics["episodes"]) == (
                policy,
                n,
                2,
            )
            assert f"policy={policy}" in made["overrides"] and f"n_objects={n}" in made["overrides"]
    (record,) = tmp_path.glob("sweeps/*/multirun.yaml")
    assert "policy=expert,random" in record.read_text()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["policy=model"], "policy=model needs run=DIR"),
        (["policy=model", "run=no/such/run"], "run 'no/such/run' does not exist"),
        (["n_objects=0"], "n_objects must be >= 1, got 0"),
    ],
)
def test_bad_input_gets_one_line_and_a_nonzero_exit(args: list[str], message: str, tmp_path: Path) -> None:
    result = pantry_rollout(*args, f"out={tmp_path}/o")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pantry rollout: error: ") and message in lines[0]
    assert not (tmp_path / "o").exists()
