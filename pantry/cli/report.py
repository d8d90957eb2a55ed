"""pantry report sweep=runs/paper out=runs/paper/report

Gathers every run under a sweep folder into results.parquet, draws the paper's
figures 5 and 6 (and confusion matrices, rollout success when present), and
writes REPORT.md with our numbers beside the paper's.
"""

from __future__ import annotations

from omegaconf import DictConfig

from pantry import keys
from pantry.cli.app import to_schema
from pantry.config import ReportConfig
from pantry.report import write_report


def run(cfg: DictConfig) -> None:
    config: ReportConfig = to_schema(cfg)
    summary = write_report(config.sweep, config.out, overwrite=config.overwrite)
    figures = sum(path.endswith(".png") for path in summary["written"])
    print(
        f"wrote {config.out}/{keys.REPORT_FILE}: {summary['runs']} runs gathered from {config.sweep}, "
        f"{summary['results_rows']} rows in {keys.RESULTS_FILE}, {figures} figures"
    )
