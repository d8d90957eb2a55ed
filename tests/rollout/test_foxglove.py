"""What Foxglove gets: the official schema, a label per object, and a layout for pantry's topics."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pantry import keys
from pantry.rollout.logs.foxglove_scene import SCENE_SCHEMA, object_text, scene_update
from pantry.rollout.logs.messages import STATE_SCHEMA
from pantry.rollout.records import EpisodeHeader, Move, StepRecord, Table

LAYOUT = Path(__file__).parents[2] / "docs" / "foxglove" / "pantry-rollout.layout.json"


def _step() -> tuple[EpisodeHeader, StepRecord]:
    sizes = np.full((2, 3), 0.05)
    pos = np.array([[0.1, 0.1, 0.0], [0.3, 0.1, 0.0]])
    header = EpisodeHeader(0, 0, 2, "gnn", ["a", "b"], sizes, pos, pos + 0.1, Table(0.8, 0.6, 0.3))
    probs = np.array([[0.7, 0.2, 0.1], [0.1, 0.3, 0.6]])
    return header, StepRecord(0, 0, pos, np.array([0, 1]), probs, Move(0, keys.TARGET, pos[0] + 0.1))


def test_the_schema_is_foxgloves_own() -> None:
    entity = SCENE_SCHEMA["properties"]["entities"]["items"]
    assert SCENE_SCHEMA["title"] == keys.SCHEMA_SCENE
    # the official schema describes every primitive, which the old hand subset did not
    assert {"texts", "spheres", "models"} <= set(entity["properties"])
    assert "text" in entity["properties"]["texts"]["items"]["properties"]


def test_with_scene_text_each_object_carries_a_label_with_both_classes_and_probabilities() -> None:
    header, step = _step()
    update, _ = scene_update(header, step, 5_000_000_000, set(), text=True)
    entities = {e["id"]: e for e in update["entities"]}
    first, second = entities["labels"]["texts"]
    assert second["text"] == "1 intermediate | expert leave | t 0.10 l 0.30 i 0.60"
    assert second["text"] == object_text(step, 1, 2)
    assert first["text"] == "0 target | expert target | t 0.70 l 0.20 i 0.10"
    # above the box's top face: the box stands on z = 0 and is 0.05 tall
    assert second["pose"]["position"]["z"] == pytest.approx(0.05 + 0.02)
    # without it the step's scene has no labels
    plain, _ = scene_update(header, step, 5_000_000_000, set())
    assert [e["id"] for e in plain["entities"]] == ["objects", "move"]


def test_the_saved_layout_places_every_panel_it_configures() -> None:
    """Every configured panel sits in the layout tree once, and each is one of Foxglove's built-in
    kinds (its id's prefix); which topics they name is checked against a logged simulated
    rollout in tests/sim/test_loop_log.py."""
    layout = json.loads(LAYOUT.read_text())
    panels = layout["configById"]

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(panels)
    assert {name.split("!")[0] for name in panels} == {"3D", "Image", "Plot", "RawMessages"}
    assert panels["3D!scene"]["followTf"] == keys.SCENE_FRAME_ID
    assert {"probs", "move"} <= set(STATE_SCHEMA["properties"])  # what the raw panels show


def test_rerun_mcap_info_summarises_a_log_with_nothing_to_download(tmp_path: Path) -> None:
    """`rerun mcap info LOG` (the rerun-sdk pantry installs) lists the topics and counts."""
    import os
    import subprocess
    import sys

    from pantry.rollout.logs.rollout_log import RolloutLogWriter
    from pantry.rollout.records import Outcome

    header, step = _step()
    path = tmp_path / "rollouts.mcap"
    with RolloutLogWriter(path, config_yaml="a: 1\n", provenance={}) as log:
        log.write_header(header)
        log.write_step(step)
        log.write_outcome(Outcome(0, False, 1, 2, 0, "step_budget"))
    rerun = Path(sys.executable).with_name("rerun")
    result = subprocess.run(
        [str(rerun), "mcap", "info", str(path)], capture_output=True, text=True, env={**os.environ, "CI": "1"}
    )
    assert result.returncode == 0, result.stderr
    for topic in (keys.TOPIC_EPISODE, keys.TOPIC_SCENE, keys.TOPIC_OUTCOME):
        assert topic in result.stdout
    assert "Channels" in result.stdout and "zstd" in result.stdout
