"""The `pantry` command: one sub-command per pipeline stage."""

from __future__ import annotations

import difflib
import importlib
import os
import sys

from pantry.cli import fast
from pantry.errors import PantryError

# stage -> (module, one-line summary). Modules load lazily so `pantry --help` is quick.
STAGES = {
    "generate": ("pantry.cli.generate", "scenes and expert labels into a Parquet dataset"),
    "merge": ("pantry.cli.merge", "the shards of one dataset (generate shard=K num_shards=N) into one"),
    "train": ("pantry.cli.train", "train a model (gnn, mlp, baseline, ...) on datasets"),
    "evaluate": ("pantry.cli.evaluate", "zero-shot accuracy of a trained run across object counts"),
    "rollout": ("pantry.cli.rollout", "run a policy closed-loop, log every episode to MCAP"),
    "replay": ("pantry.cli.replay", "stream an MCAP log or a dataset's episodes to Rerun"),
    "report": ("pantry.cli.report", "tables, figures and REPORT.md for a sweep folder"),
    "reproduce": ("pantry.cli.reproduce", "the paper's whole protocol in one command"),
}
NOT_HYDRA = {"replay"}  # takes a path and plain flags rather than config overrides

USAGE = "usage: pantry <stage> [overrides ...]   (pantry <stage> --help shows the stage's config)"
COMPLETION_FLAGS = ("-sc", "--shell-completion")


def _help() -> str:
    width = max(map(len, STAGES))
    lines = [USAGE, "", "stages:"]
    lines += [f"  {name:<{width}}  {summary}" for name, (_, summary) in STAGES.items()]
    lines += [
        "",
        "Overrides are Hydra's: key=value, group=option, -m for sweeps (a=1,2,3).",
        'pantry --version prints the version; eval "$(pantry -sc install=bash)" enables tab completion.',
    ]
    return "\n".join(lines)


def _version() -> str:
    import hydra

    import pantry

    return f"pantry {pantry.__version__} (Hydra {hydra.__version__})"


def _shell_completion(argv: list[str]) -> int:
    """Hydra's shell completion for the `pantry` command as a whole.

    Hydra completes one app; pantry is one app per stage. The script that
    `pantry -sc install=bash` prints calls back `pantry -sc query=bash` with the
    line typed so far in $COMP_LINE: a stage name is completed here, anything after
    it by Hydra with the stage's config (the line handed on starts at the stage).
    """
    action = next((a for a in argv if "=" in a), "")
    if not action.startswith("query="):  # install= / uninstall=: the script does not depend on the stage
        from pantry.cli.app import run_stage

        return run_stage("generate", list(argv), _no_task)
    line = os.environ.get("COMP_LINE", "")
    words = line.split()
    typing_stage = len(words) < 2 or (len(words) == 2 and not line.endswith(" "))
    if typing_stage:
        prefix = words[1] if len(words) == 2 else ""
        print(" ".join(name for name in STAGES if name.startswith(prefix)))
        return 0
    stage = words[1]
    if stage not in STAGES or stage in NOT_HYDRA:
        return 0  # nothing to offer: the shell falls back to completing file names
    line = line[line.index(stage) :]
    answer = fast.complete(line, _snapshot(stage))
    if answer is not None:
        print(" ".join(answer))
        return 0
    from pantry.cli.app import run_stage  # the earlier words change the config: Hydra answers

    os.environ["COMP_LINE"] = line
    return run_stage(stage, list(argv), _no_task)


def _no_task(cfg: object) -> None:
    """Completion and the install script need the config, never a stage's code (nor torch)."""


def _snapshot(stage: str) -> dict:
    from pantry.paths import find_config_dir

    return fast.load_snapshot(stage, find_config_dir(), STAGES[stage][1])


def _stage_help(stage: str, rest: list[str]) -> int | None:
    """`pantry <stage> --help [overrides]` without the stage's code; None when Hydra's own
    help was asked for (--hydra-help and other flags beside --help)."""
    if any(a.startswith("-") and a not in ("-h", "--help") for a in rest):
        return None
    overrides = [a for a in rest if a not in ("-h", "--help")]
    if not overrides:
        print(_snapshot(stage)["help"])
        return 0
    from pantry.cli.app import print_stage_help

    print_stage_help(stage, overrides, STAGES[stage][1])
    return 0


def _unknown_stage(stage: str) -> str:
    close = difflib.get_close_matches(stage, list(STAGES), n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return f"unknown stage {stage!r}{hint} (stages: {', '.join(STAGES)})"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help"):
        print(_help())
        return 0
    if argv[0] in ("-V", "--version"):
        print(_version())
        return 0
    if argv[0] in COMPLETION_FLAGS or (argv[0] in STAGES and any(a in COMPLETION_FLAGS for a in argv)):
        try:
            return _shell_completion([a for a in argv if a not in STAGES])
        except PantryError as err:
            print(f"pantry: error: {err}", file=sys.stderr)
            return 2
    stage, rest = argv[0], argv[1:]
    if not sys.stdout.isatty():  # a pipe or a log file: Ray's task lines without colour codes
        os.environ.setdefault("RAY_COLOR_PREFIX", "0")
    if stage not in STAGES:
        print(f"pantry: error: {_unknown_stage(stage)}", file=sys.stderr)
        return 2
    try:
        if stage not in NOT_HYDRA and any(a in ("-h", "--help") for a in rest):
            code = _stage_help(stage, rest)
            if code is not None:
                return code
        module = importlib.import_module(STAGES[stage][0])
        if stage in NOT_HYDRA:
            return module.main(rest)
        from pantry.cli.app import run_stage

        return run_stage(stage, rest, module.run, summary=STAGES[stage][1])
    except PantryError as err:
        print(f"pantry {stage}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"pantry {stage}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `pantry train --help | head`: the reader left; nothing to report
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
