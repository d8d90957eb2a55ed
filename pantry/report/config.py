"""The config schema of `pantry report` (registered by `pantry.config` as `report_schema`)."""

from __future__ import annotations

from dataclasses import dataclass


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(message)


@dataclass
class ReportConfig:
    """`pantry report`: tables, figures and REPORT.md for every run under a sweep folder."""

    sweep: str = "runs/paper"  # searched recursively for run folders (metrics.json + checkpoint.pt)
    out: str = "${sweep}/report"  # beside the runs, so a sweep folder carries its own report

    def __post_init__(self) -> None:
        _require(bool(self.sweep), "sweep must name a folder, got an empty string")
        _require(bool(self.out), "out must name a folder, got an empty string")
