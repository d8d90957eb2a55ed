"""`pantry replay`: stream a rollout log or a dataset folder to Rerun.

    pantry replay runs/gnn_s0/rollout/rollouts.mcap --save episodes.rrd
    pantry replay datasets/n5_s0 --episode 3 --spawn

PATH is an MCAP rollout log (`pantry rollout`), a dataset folder (`pantry
generate`), or a sweep folder of training runs: then every run's training metrics
go into one recording, one entity path per run (`training/<run>/<split>/<metric>`),
so seeds overlay in one plot. With none of --save / --spawn / --connect it saves `<stem>.rrd` beside
PATH. A truncated log (a killed rollout) replays every episode it still holds.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import rerun as rr

from pantry import keys
from pantry.dataset import is_dataset
from pantry.errors import PantryError
from pantry.replay.blueprint import replay_blueprint
from pantry.replay.from_dataset import episodes_from_dataset
from pantry.replay.to_rerun import log_episodes, save_rrd
from pantry.replay.training import find_runs, save_training_rrd
from pantry.rollout.logs.rollout_log import read_rollout_log
from pantry.rollout.records import Episode

FLUSH_TIMEOUT_S = 30.0  # ample for a local viewer; a missing one fails in bounded time


CONNECT_SCHEMES = ("rerun://", "rerun+http://", "rerun+https://")  # what Rerun's gRPC client takes


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pantry replay", description="Stream a rollout log or a dataset folder to Rerun."
    )
    parser.add_argument("path", type=Path, help="an MCAP rollout log, a dataset folder or a sweep of runs")
    sink = parser.add_mutually_exclusive_group()
    sink.add_argument("--save", type=Path, metavar="FILE.rrd", help="write an .rrd file")
    sink.add_argument("--spawn", action="store_true", help="open a Rerun viewer")
    sink.add_argument("--connect", metavar="URL", help="send to a running viewer (gRPC URL)")
    parser.add_argument("--episode", type=int, metavar="K", help="only episode K (default: all)")
    return parser


def _default_rrd(path: Path) -> Path:
    # Beside the input, never inside a dataset folder: that folder is a DVC output.
    path = path.resolve()  # `pantry replay .` names the folder, not ""
    return path.with_name(f"{path.stem if path.is_file() else path.name}.rrd")


def _load(path: Path) -> tuple[list[Episode], str | None]:
    """The episodes at `path`, and a note for a truncated log."""
    if path.is_dir():
        return episodes_from_dataset(path), None
    log = read_rollout_log(path)
    note = None
    if log.truncated:
        note = (
            f"{path} is truncated: recovered {log.messages} messages "
            f"({len(log.episodes)} episodes) from its complete chunks"
        )
    return log.episodes, note


def _select(episodes: list[Episode], episode: int | None, path: Path) -> list[Episode]:
    if episode is None:
        return episodes
    chosen = [e for e in episodes if e.header.episode == episode]
    if not chosen:
        numbers = [e.header.episode for e in episodes]
        have = f"episodes {min(numbers)}..{max(numbers)}" if numbers else "no episodes"
        raise PantryError(f"episode {episode} is not in {path} (it has {have})")
    return chosen


def _replay_sweep(path: Path, args: argparse.Namespace) -> int:
    if args.spawn or args.connect or args.episode is not None:
        raise PantryError(f"{path} is a sweep of training runs: replay it with --save FILE.rrd (or no flag)")
    out = args.save if args.save is not None else _default_rrd(path)
    if out.suffix != ".rrd":
        raise PantryError(f"--save {out}: expected a file name ending in .rrd")
    logged = save_training_rrd(path, out)
    print(f"pantry replay: wrote the training metrics of {len(logged)} runs to {out}")
    return 0


def main(argv: list[str]) -> int:
    """Run `pantry replay` with `argv` (the words after `replay`); PantryError on bad input."""
    args = _parser().parse_args(argv)
    path: Path = args.path
    if not path.exists():
        raise PantryError(f"{path}: no such file or folder")
    if path.is_dir() and not is_dataset(path) and find_runs(path):
        return _replay_sweep(path, args)
    episodes, note = _load(path)
    if note is not None:
        print(f"pantry replay: {note}")
    episodes = _select(episodes, args.episode, path)
    steps = sum(len(e.steps) for e in episodes)
    if args.connect and not args.connect.startswith(CONNECT_SCHEMES):
        # before any recording exists: one that is dropped unsent warns on its own lines
        raise PantryError(
            f"--connect {args.connect!r}: not a viewer URL (one of {', '.join(CONNECT_SCHEMES)}; "
            "e.g. rerun+http://127.0.0.1:9876/proxy)"
        )
    if args.spawn or args.connect:
        rec = rr.RecordingStream(keys.RERUN_APP_ID)
        if args.spawn:
            rec.spawn(default_blueprint=replay_blueprint(sim=any(e.sim for e in episodes)))
            where = "a new Rerun viewer"
        else:
            where = args.connect
            try:
                rec.connect_grpc(
                    args.connect, default_blueprint=replay_blueprint(sim=any(e.sim for e in episodes))
                )
            except Exception as err:  # Rerun raises its own types for a URL it cannot parse
                first_line = str(err).splitlines()[0] if str(err) else type(err).__name__
                raise PantryError(
                    f"--connect {args.connect!r}: {first_line} (a viewer's URL looks like "
                    "rerun+http://127.0.0.1:9876/proxy)"
                ) from None
        log_episodes(rec, episodes)
        try:
            # Bounded: with no viewer listening an unbounded flush waits forever.
            rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
        except RuntimeError as err:
            first_line = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise PantryError(f"cannot send to {where}: {first_line}") from None
        print(f"pantry replay: sent {len(episodes)} episodes ({steps} steps) to {where}")
        return 0
    out = args.save if args.save is not None else _default_rrd(path)
    if out.suffix != ".rrd":
        raise PantryError(f"--save {out}: expected a file name ending in .rrd")
    if out.is_dir():
        raise PantryError(f"--save {out}: is a folder; name a file ending in .rrd")
    summary = save_rrd(episodes, out)
    print(f"pantry replay: wrote {summary.episodes} episodes ({summary.steps} steps) to {out}")
    return 0
