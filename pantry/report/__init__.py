"""pantry.report: a sweep's runs gathered into tables, the paper's figures and REPORT.md.

The names load lazily, so `import pantry.report` stays cheap (no torch, no
matplotlib) until a report is actually written.
"""

from __future__ import annotations

import importlib
from typing import Any

_NAMES = {
    "Run": "pantry.report.collect",
    "Sweep": "pantry.report.collect",
    "collect_sweep": "pantry.report.collect",
    "write_report": "pantry.report.write",
}
__all__ = sorted(_NAMES)


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module 'pantry.report' has no attribute {name!r}")
    return getattr(importlib.import_module(_NAMES[name]), name)
