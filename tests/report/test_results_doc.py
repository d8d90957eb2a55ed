"""docs/results.md's tables from a REPORT.md: a small hand-made report, the doc expected by hand."""

from __future__ import annotations

from pathlib import Path

import pytest

from pantry.errors import PantryError
from pantry.report.results_doc import main, regenerate, report_tables

REPORT = """# Report: `paper`

## Test accuracy beside the paper (section 4.2, figure 6)

Final test accuracy of each run.

| model | runs | min | mean | max | paper |
|---|---|---|---|---|---|
| GNN | 10 | 78.4 % | 80.2 % | 81.7 % | > 95 % |
| baseline | 10 | 64.8 % | 65.6 % | 66.7 % | ≈ 62 % |

## Closed-loop rollouts

| model | policy | objects | success (mean) |
|---|---|---|---|
| GNN | masked | 5 | 76.0 % |
| GNN | masked | 15 | 5.0 % |
| GNN | random | 5 | 13.0 % |

## Configs and seeds

| model | epochs |
|---|---|
| GNN | 100 |

| run | seed |
|---|---|
| `train/gnn_s0` | 0 |
"""

DOC = """# Results

Prose stays.

<!-- from-report paper "Test accuracy beside the paper (section 4.2, figure 6)" columns="model,min,mean,max,paper" -->
| model | ours |
|---|---|
| GNN | 1 % (hand-copied, stale) |
<!-- end from-report -->

More prose.

<!-- from-report paper "Closed-loop rollouts" columns="objects,success (mean)" where="policy=masked" -->
<!-- end from-report -->

<!-- from-report paper "Configs and seeds" table=1 -->
old
<!-- end from-report -->

<!-- from-report sim "Simulated rollouts" -->
| kept | as it is |
<!-- end from-report -->
"""

EXPECTED = """# Results

Prose stays.

<!-- from-report paper "Test accuracy beside the paper (section 4.2, figure 6)" columns="model,min,mean,max,paper" -->
| model | min | mean | max | paper |
|---|---|---|---|---|
| GNN | 78.4 % | 80.2 % | 81.7 % | > 95 % |
| baseline | 64.8 % | 65.6 % | 66.7 % | ≈ 62 % |
<!-- end from-report -->

More prose.

<!-- from-report paper "Closed-loop rollouts" columns="objects,success (mean)" where="policy=masked" -->
| objects | success (mean) |
|---|---|
| 5 | 76.0 % |
| 15 | 5.0 % |
<!-- end from-report -->

<!-- from-report paper "Configs and seeds" table=1 -->
| run | seed |
|---|---|
| `train/gnn_s0` | 0 |
<!-- end from-report -->

<!-- from-report sim "Simulated rollouts" -->
| kept | as it is |
<!-- end from-report -->
"""


def test_the_generated_sections_are_the_reports_cells() -> None:
    assert regenerate(DOC, {"paper": REPORT}) == EXPECTED


def test_tables_are_found_under_their_heading_in_order() -> None:
    tables = report_tables(REPORT)
    assert list(tables) == [
        "Test accuracy beside the paper (section 4.2, figure 6)",
        "Closed-loop rollouts",
        "Configs and seeds",
    ]
    assert [t.header for t in tables["Configs and seeds"]] == [["model", "epochs"], ["run", "seed"]]
    assert tables["Closed-loop rollouts"][0].rows[2] == ["GNN", "random", "5", "13.0 %"]


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ('paper "No such heading"', "no table 0 under the heading 'No such heading'"),
        ('paper "Closed-loop rollouts" columns="model,steps"', "no column 'steps'"),
        ('paper "Closed-loop rollouts" where="policy=ordered"', "no row has"),
        ('paper "Closed-loop rollouts" colour=red', "unknown option 'colour=red'"),
    ],
)
def test_a_block_the_report_cannot_fill_is_a_one_line_error(spec: str, message: str) -> None:
    doc = f"<!-- from-report {spec} -->\n<!-- end from-report -->\n"
    with pytest.raises(PantryError, match=message.replace("(", r"\(")) as err:
        regenerate(doc, {"paper": REPORT})
    assert "\n" not in str(err.value)


def test_the_command_rewrites_checks_and_leaves_a_bad_run_unwritten(tmp_path: Path, capsys) -> None:
    report, doc = tmp_path / "REPORT.md", tmp_path / "results.md"
    report.write_text(REPORT)
    doc.write_text(DOC)
    assert main([str(doc), "--report", f"paper={report}", "--check"]) == 1
    assert doc.read_text() == DOC  # --check writes nothing
    assert main([str(doc), "--report", f"paper={report}"]) == 0
    assert doc.read_text() == EXPECTED
    assert main([str(doc), "--report", f"paper={report}", "--check"]) == 0
    broken = EXPECTED.replace('"Closed-loop rollouts"', '"Closed loop"')
    doc.write_text(broken)
    assert main([str(doc), "--report", f"paper={report}"]) == 2
    assert doc.read_text() == broken  # nothing half-written
    err = capsys.readouterr().err.strip()
    assert err.startswith("results_doc: error: ") and "'Closed loop'" in err and "\n" not in err


@pytest.mark.slow
def test_the_committed_docs_hold_what_the_paper_profile_reports(tmp_path: Path) -> None:
    """`pantry reproduce profile=paper` from nothing, then the docs' generated tables are current."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[2]
    out = tmp_path / "paper"
    pantry = Path(sys.executable).with_name("pantry")
    subprocess.run(
        [str(pantry), "reproduce", "profile=paper", f"out={out}", f"data_root={tmp_path / 'datasets'}"],
        check=True,
        capture_output=True,
        cwd=tmp_path,
    )
    docs = [str(root / "docs" / "results.md"), str(root / "README.md")]
    assert main([*docs, "--report", f"paper={out / 'report' / 'REPORT.md'}", "--check"]) == 0


SIM_REPORT = """# Report: `sim`

### Seconds per step

| objects | perception | steps | perception | arm |
|---|---|---|---|---|
| 5 | camera | 73 | 0.131 | 7.4 |
"""


def test_a_header_that_repeats_a_name_is_copied_by_position() -> None:
    # the sim report names the condition and perception's seconds alike: the second cell must
    # not be filled from the first (docs/sim.md read "camera" where 0.131 s stood)
    doc = '<!-- from-report sim "Seconds per step" -->\n<!-- end from-report -->\n'
    assert regenerate(doc, {"sim": SIM_REPORT}) == (
        '<!-- from-report sim "Seconds per step" -->\n'
        "| objects | perception | steps | perception | arm |\n"
        "|---|---|---|---|---|\n"
        "| 5 | camera | 73 | 0.131 | 7.4 |\n"
        "<!-- end from-report -->\n"
    )
    with pytest.raises(PantryError, match="column 'perception' is ambiguous"):
        regenerate(
            doc.replace('"Seconds per step"', '"Seconds per step" columns="objects,perception"'),
            {"sim": SIM_REPORT},
        )
