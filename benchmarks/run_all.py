"""Run every benchmark at `make bench` sizes and write one markdown file of their figures.

    python benchmarks/run_all.py [--out benchmarks/results.md] [--only train rollout ...]

Each benchmark runs as its own process (so one's imports and caches do not help
another) and prints its own table, ratios measured within that run; this file
gathers them under one summary table (benchmark, command, seconds, status) and
the headline lines (`name: value (goal ...)`) each printed. Sized to finish in
under five minutes on two cores.
"""

from __future__ import annotations

import argparse
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
BENCHMARKS = {  # name -> arguments at make-bench size
    "generate": ["generate.py", "--scale", "0.3", "--repeat", "1", "--large", "20000"],
    "train": ["train.py", "--epochs", "100", "--repeats", "1"],
    "graph_conv": ["graph_conv.py", "--objects", "5", "15", "50", "--repeats", "5"],
    "rollout": ["rollout.py", "--episodes", "5", "--repeats", "3"],
    "sim_step": ["sim_step.py", "5", "2"],
}
HEADLINE = re.compile(r"goal|/ floor|seeds /|graphs/s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(HERE / "results.md"))
    parser.add_argument("--only", nargs="+", choices=sorted(BENCHMARKS), default=list(BENCHMARKS))
    args = parser.parse_args()
    summary, sections = [], []
    for name in args.only:
        command = [sys.executable, str(HERE / BENCHMARKS[name][0]), *BENCHMARKS[name][1:]]
        shown = " ".join(["python", f"benchmarks/{BENCHMARKS[name][0]}", *BENCHMARKS[name][1:]])
        print(f"== {shown}", flush=True)
        start = time.perf_counter()
        done = subprocess.run(command, capture_output=True, text=True)
        seconds = time.perf_counter() - start
        output = done.stdout.strip()
        print(output, flush=True)
        status = "ok" if done.returncode == 0 else f"failed ({done.returncode})"
        if done.returncode:
            output += "\n" + done.stderr.strip()[-1500:]
        headlines = [line.strip() for line in output.splitlines() if HEADLINE.search(line)]
        summary.append((name, shown, seconds, status, headlines))
        sections.append(f"## {name}\n\n`{shown}`\n\n```\n{output}\n```\n")
    lines = [
        "# Benchmarks",
        "",
        f"`make bench` on {platform.machine()} with {platform.python_version()}, "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. Ratios are measured within one run.",
        "",
        "| benchmark | seconds | status | headline figures |",
        "|---|---|---|---|",
    ]
    for name, _, seconds, status, headlines in summary:
        lines.append(f"| {name} | {seconds:.0f} | {status} | {'<br>'.join(headlines) or '-'} |")
    text = "\n".join(lines) + "\n\n" + "\n".join(sections)
    Path(args.out).write_text(text)
    print(f"wrote {args.out}")
    if any(status != "ok" for _, _, _, status, _ in summary):
        sys.exit(1)


if __name__ == "__main__":
    main()
