"""The labeller and the expert's move choice reproduce the golden states exactly.

The states live in tests/golden/ (copied from the project's shared golden file, with
its README), so a fresh clone runs all of them; a missing or short file fails.
Both pantry and the reference of tests/reference/ must give the recorded labels.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pantry.expert import analyse, choose_node
from pantry.world import Scene, Table
from tests.reference import RefState, choose
from tests.reference import analyse as ref_analyse

GOLDEN = Path(__file__).resolve().parents[1] / "golden" / "expert_labels.jsonl"
COUNT = 55  # lines in the golden file; a test per line even when the file is missing


def golden_state(index: int) -> dict:
    if not GOLDEN.exists():
        pytest.fail(f"golden file missing: {GOLDEN}")
    lines = GOLDEN.read_text().splitlines()
    assert len(lines) == COUNT, f"{GOLDEN} has {len(lines)} states, expected {COUNT}"
    return json.loads(lines[index])


@pytest.mark.parametrize("index", range(COUNT), ids=[f"line{i + 1}" for i in range(COUNT)])
def test_pantry_reproduces_golden_state(index: int) -> None:
    state = golden_state(index)
    scene = Scene(state["object_types"], state["sizes"], state["pos"], state["goal"], Table())
    labels = analyse(scene).labels
    assert labels.tolist() == state["labels"], state["rules"]
    assert choose_node(scene, labels) == (state["move"]["node"], state["move"]["kind"])


@pytest.mark.parametrize("index", range(COUNT), ids=[f"line{i + 1}" for i in range(COUNT)])
def test_reference_reproduces_golden_state(index: int) -> None:
    state = golden_state(index)
    ref = RefState.of(state["sizes"], state["pos"], state["goal"])
    labels = ref_analyse(ref).labels
    assert labels == state["labels"], state["rules"]
    assert choose(ref, labels) == (state["move"]["node"], state["move"]["kind"])


def test_golden_file_is_present_and_covers_every_rule() -> None:
    assert GOLDEN.exists(), f"golden file missing: {GOLDEN}"
    assert (GOLDEN.parent / "README.md").exists(), "the golden states' README is missing"
    states = [json.loads(line) for line in GOLDEN.read_text().splitlines()]
    rules = {rule for state in states for rule in state["rules"]}
    assert len(states) == COUNT and len(rules) >= 5
    assert {tuple(s["labels"]).count(2) > 0 for s in states} == {True, False}  # some park, some not
