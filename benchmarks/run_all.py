"""Run every benchmark at `make bench` sizes and write one markdown file of their figures.

    python benchmarks/run_all.py [--out benchmarks/results.md] [--only train rollout ...]
    python benchmarks/run_all.py --before REV     # the same scripts against pantry at REV too

Each benchmark runs as its own process (so one's imports and caches do not help
another) and prints its own table, ratios measured within that run; this file
gathers them under one summary table (benchmark, seconds, status, the headline
lines `name: value (goal ...)` each printed) and their full output. Sized to
finish in under five minutes on two cores.

With --before, each benchmark script (this checkout's) runs first against the
pantry package of commit REV, checked out into a temporary git worktree and put
first on PYTHONPATH, then against this checkout; the summary table has both
columns. The scripts fall back where an older pantry lacks an API (noted in each);
one that cannot run against REV at all shows as failed in that column.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
BENCHMARKS = {  # name -> arguments at make-bench size
    "generate": ["generate.py", "--scale", "1", "--repeat", "3", "--large", "20000"],
    "train": ["train.py", "--epochs", "100", "--repeats", "1"],
    "graph_conv": ["graph_conv.py", "--objects", "5", "15", "50", "--repeats", "5"],
    "rollout": [
        "rollout.py",
        "--episodes",
        "20",
        "--repeats",
        "5",
    ],  # issue 24: the writer's share in each of 5
    "planning": ["planning.py", "--counts", "15", "50", "100", "--episodes", "2", "--repeats", "2"],
    "sim_step": ["sim_step.py", "5", "2"],
    "cli_start": ["cli_start.py", "--calls", "3"],
    "pairwise": ["pairwise.py", "--counts", "5", "15", "30", "50", "--graphs", "200", "--repeats", "1"],
}
HEADLINE = re.compile(r"goal|/ floor|seeds /|/ pantry|/ python|overhead|logged rollouts:")


def run(name: str, pythonpath: str | None) -> tuple[str, float, str, list[str]]:
    """(output, seconds, status, headline lines) of one benchmark, against `pythonpath`'s pantry."""
    command = [sys.executable, str(HERE / BENCHMARKS[name][0]), *BENCHMARKS[name][1:]]
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath + os.pathsep + env.get("PYTHONPATH", "")
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, env=env)
    seconds = time.perf_counter() - start
    output = done.stdout.strip()
    status = "ok" if done.returncode == 0 else f"failed ({done.returncode})"
    if done.returncode:
        output += "\n" + done.stderr.strip()[-1500:]
    headlines = [  # a table's own rows stay in its section
        line.strip()
        for line in output.splitlines()
        if HEADLINE.search(line) and not line.lstrip().startswith("|")
    ]
    return output, seconds, status, headlines


def checkout(rev: str, where: Path) -> Path:
    """A detached git worktree of `rev` under `where` (removed by the caller)."""
    tree = where / "before"
    subprocess.run(
        ["git", "-C", str(HERE.parent), "worktree", "add", "--detach", str(tree), rev],
        check=True,
        capture_output=True,
    )
    return tree


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(HERE / "results.md"))
    parser.add_argument("--only", nargs="+", choices=sorted(BENCHMARKS), default=list(BENCHMARKS))
    parser.add_argument("--before", metavar="REV", help="also run against pantry at this commit")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="pantry-bench-") as tmp:
        before = checkout(args.before, Path(tmp)) if args.before else None
        try:
            results = {}
            for name in args.only:
                shown = " ".join(["python", f"benchmarks/{BENCHMARKS[name][0]}", *BENCHMARKS[name][1:]])
                for side, path in ([("before", str(before))] if before else []) + [("after", None)]:
                    print(f"== {shown}" + (f"  [{side}]" if before else ""), flush=True)
                    results[name, side] = run(name, path)
                    print(results[name, side][0], flush=True)
        finally:
            if before is not None:
                subprocess.run(
                    ["git", "-C", str(HERE.parent), "worktree", "remove", "--force", str(before)],
                    capture_output=True,
                )
    sides = ["before", "after"] if args.before else ["after"]
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    load = " / ".join(f"{x:.1f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"
    lines = [
        "# Benchmarks",
        "",
        f"`make bench` on {platform.machine()} with {platform.python_version()}, {when}, load average "
        f"at the end {load} (1 / 5 / 15 min). Ratios are measured within one run.",
        "",
        "The paper profile's wall time per stage, fresh and re-run: benchmarks/reproduce_profile.md.",
    ]
    if args.before:
        lines += [
            "",
            f"Before: the same scripts against pantry at `{args.before}` "
            f"(`python benchmarks/run_all.py --before {args.before}`); after: this checkout.",
        ]
    header = " | ".join(f"{side} s | {side} status | {side} headline figures" for side in sides)
    lines += ["", f"| benchmark | {header} |", "|---" * (1 + 3 * len(sides)) + "|"]
    for name in args.only:
        cells = []
        for side in sides:
            _, seconds, status, headlines = results[name, side]
            cells += [f"{seconds:.0f}", status, "<br>".join(h.replace("|", "\\|") for h in headlines) or "-"]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    sections = []
    for name in args.only:
        shown = " ".join(["python", f"benchmarks/{BENCHMARKS[name][0]}", *BENCHMARKS[name][1:]])
        for side in sides:
            title = f"## {name}" + (f" ({side})" if args.before else "")
            sections.append(f"{title}\n\n`{shown}`\n\n```\n{results[name, side][0]}\n```\n")
    text = "\n".join(lines) + "\n\n" + "\n".join(sections)
    Path(args.out).write_text(text)
    print(f"wrote {args.out}")
    if any(results[name, "after"][2] != "ok" for name in args.only):
        sys.exit(1)


if __name__ == "__main__":
    main()
