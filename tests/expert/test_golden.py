"""The labeller and the expert's move choice reproduce the shared golden states exactly."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pantry.expert import analyse, choose_node
from pantry.world import Scene, Table

GOLDEN = Path(__file__).resolve().parents[3] / "shared" / "golden" / "expert_labels.jsonl"
STATES = [json.loads(line) for line in GOLDEN.read_text().splitlines()] if GOLDEN.exists() else []


@pytest.mark.skipif(not STATES, reason=f"golden file not found at {GOLDEN}")
@pytest.mark.parametrize("state", STATES, ids=[f"line{i + 1}" for i in range(len(STATES))])
def test_golden_state(state: dict) -> None:
    scene = Scene(state["object_types"], state["sizes"], state["pos"], state["goal"], Table())
    labels = analyse(scene).labels
    assert labels.tolist() == state["labels"], state["rules"]
    assert choose_node(scene, labels) == (state["move"]["node"], state["move"]["kind"])


def test_golden_file_covers_every_rule() -> None:
    if not STATES:
        pytest.skip("golden file not found")
    rules = {rule for state in STATES for rule in state["rules"]}
    assert len(STATES) >= 50 and len(rules) >= 5
