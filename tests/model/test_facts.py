"""What each model is handed: one record (pantry.config.MODEL_FACTS) for the registry, the
world rule, REPORT.md, and the tables of README and docs/planners.md."""

from __future__ import annotations

import re
from pathlib import Path

from pantry.config import MODEL_FACTS, REFERENCE_FACTS, model_config, model_facts
from pantry.model import MODELS

ROOT = Path(__file__).resolve().parents[2]
OPTIONS = sorted(p.stem for p in (ROOT / "conf" / "model").glob("*.yaml"))


def test_every_network_has_facts_and_every_fact_a_network() -> None:
    assert set(MODELS) == set(MODEL_FACTS)
    assert not set(MODELS) & set(REFERENCE_FACTS)


def expected_rows() -> list[str]:
    rows = []
    for option in OPTIONS:
        facts = model_facts(model_config(option).name)
        rows.append(f"| `{option}` | {facts.sees} | {facts.serves()} |")
    facts = REFERENCE_FACTS["tree"]
    return rows + [f"| tree (reference, profile=beyond) | {facts.sees} | {facts.serves()} |"]


def test_readme_lists_what_every_model_is_handed() -> None:
    """README's table has one row per conf/model option, as MODEL_FACTS says, and no other."""
    readme = (ROOT / "README.md").read_text()
    section = readme.split("| model | handed | serves |", 1)[1].split("\n\n", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| ") and "---" not in line]
    assert rows == expected_rows()


def test_planners_doc_marks_each_model_it_names() -> None:
    """docs/planners.md names a model as `name` (*what it is handed*) at its first mention."""
    text = (ROOT / "docs" / "planners.md").read_text()
    named = [o for o in OPTIONS if f"`{o}`" in text]
    assert named  # it discusses models
    for option in named:
        sees = model_facts(model_config(option).name).sees
        first = re.search(rf"`{option}`( \(\*[^*]+\*\))?", text)
        assert first is not None and first.group(1) == f" (*{sees}*)", option
