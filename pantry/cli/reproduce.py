"""pantry reproduce profile=paper out=runs/paper       (profile=smoke: the same protocol, tiny)

Generates the data, trains every model for every seed, evaluates zero-shot, and
writes the report; each stage prints its wall time and skips work already done.
"""

from __future__ import annotations

import statistics

from omegaconf import DictConfig

from pantry.cli.app import to_schema
from pantry.config import ReproduceConfig
from pantry.reproduce.protocol import reproduce, summarise_finals


def run(cfg: DictConfig) -> None:
    config: ReproduceConfig = to_schema(cfg)
    result = reproduce(config, log=lambda line: print(line, flush=True))
    for model, accs in summarise_finals(result["finals"]).items():
        print(
            f"{model}: test accuracy mean {statistics.fmean(accs):.3f} "
            f"(min {min(accs):.3f}, max {max(accs):.3f}, {len(accs)} seeds)"
        )
    print(f"wrote {config.out} (report: {result['report']}/REPORT.md)")
