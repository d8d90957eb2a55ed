"""pantry.report: a sweep's runs gathered into tables, the paper's figures and REPORT.md."""

from pantry.report.collect import Run, Sweep, collect_sweep
from pantry.report.write import write_report

__all__ = ["Run", "Sweep", "collect_sweep", "write_report"]
