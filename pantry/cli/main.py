"""The `pantry` command: one sub-command per pipeline stage."""

from __future__ import annotations

import importlib
import sys

from pantry.errors import PantryError

# stage -> (module, one-line summary). Modules load lazily so `pantry --help` is quick.
STAGES = {
    "generate": ("pantry.cli.generate", "scenes and expert labels into a Parquet dataset"),
    "train": ("pantry.cli.train", "train a model (gnn, mlp, baseline, ...) on datasets"),
    "evaluate": ("pantry.cli.evaluate", "zero-shot accuracy of a trained run across object counts"),
    "rollout": ("pantry.cli.rollout", "run a policy closed-loop, log every episode to MCAP"),
    "replay": ("pantry.cli.replay", "stream an MCAP log or a dataset's episodes to Rerun"),
    "report": ("pantry.cli.report", "tables, figures and REPORT.md for a sweep folder"),
    "reproduce": ("pantry.cli.reproduce", "the paper's whole protocol in one command"),
}
NOT_HYDRA = {"replay"}  # takes a path and plain flags rather than config overrides

USAGE = "usage: pantry <stage> [overrides ...]   (pantry <stage> --help shows the stage's config)"


def _help() -> str:
    width = max(map(len, STAGES))
    lines = [USAGE, "", "stages:"]
    lines += [f"  {name:<{width}}  {summary}" for name, (_, summary) in STAGES.items()]
    lines += ["", "Overrides are Hydra's: key=value, group=option, -m for sweeps (a=1,2,3)."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help"):
        print(_help())
        return 0
    stage, rest = argv[0], argv[1:]
    if stage not in STAGES:
        print(f"pantry: error: unknown stage {stage!r}; choose one of {', '.join(STAGES)}", file=sys.stderr)
        return 2
    try:
        module = importlib.import_module(STAGES[stage][0])
        if stage in NOT_HYDRA:
            return module.main(rest)
        from pantry.cli.app import run_stage

        return run_stage(stage, rest, module.run)
    except PantryError as err:
        print(f"pantry {stage}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"pantry {stage}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
