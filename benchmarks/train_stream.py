"""Training from a large dataset: streamed (stream=true) against whole-table reads, peak RSS.

    python benchmarks/train_stream.py [--graphs 200000] [--objects 5] [--epochs 1] [--sizes 50000,200000]

Generates each size once with `pantry generate workers=2` (into --root, kept between
runs), then for each size trains the paper GNN once with stream=false and once with
stream=true, each in a fresh process so that its peak resident set (getrusage's
ru_maxrss of that process) is its own. Prints per run: seconds to read the data,
nodes rows read per second, training states per second over the epochs, peak RSS;
then the RSS slope between the smallest and largest size (bytes per state) and the
peak it extrapolates to at 2M states. The two runs of a size must write the same
metrics.parquet (checked, not assumed). Every figure is measured here, on this
machine, under whatever load it has (printed).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
PANTRY = str(Path(sys.executable).parent / "pantry")

from pantry.dataset.reader import is_dataset  # noqa: E402

CHILD = r"""
import json, resource, sys, time
from pantry.cli.app import compose_config, to_schema
from pantry.train import loop
from pantry.dataset import stream as stream_module
from pantry.dataset import tensors as tensors_module

args = json.loads(sys.argv[1])
cfg = to_schema(compose_config("train", args["overrides"]))
seconds = {}
for module, name in ((loop, "stream_datasets"), (loop, "load_datasets")):
    real = getattr(module, name)
    def timed(paths, real=real):
        start = time.perf_counter()
        data = real(paths)
        seconds["read"] = time.perf_counter() - start
        seconds["nodes"] = len(data.y)
        return data
    setattr(module, name, timed)
epochs = {}
final = loop.train_many([cfg], seconds_per_epoch=epochs)[0]
print(json.dumps({
    "read_s": seconds["read"], "nodes": seconds["nodes"], "epoch_s": epochs[cfg.out],
    "train_states": final["split_sizes"]["train"],
    "peak_rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
}))
"""


def generate(root: Path, graphs: int, objects: int) -> Path:
    out = root / f"n{objects}_g{graphs}"
    if not is_dataset(out):
        cmd = [PANTRY, "generate", f"n_graphs={graphs}", f"n_objects={objects}",
               "workers=2", "block_size=10000", f"out={out}", "progress=false", "overwrite=true"]  # fmt: skip
        subprocess.run(cmd, check=True)
    return out


def train(data: Path, out: Path, stream: str, epochs: int) -> dict:
    overrides = [f"data={data}", f"out={out}", f"stream={stream}", f"epochs={epochs}", "progress=false",
                 "split=graph", "overwrite=true", "batch_size=256"]  # fmt: skip
    done = subprocess.run([sys.executable, "-c", CHILD, json.dumps({"overrides": overrides})],
                          check=True, capture_output=True, text=True)  # fmt: skip
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sizes", default="50000,200000", help="states per dataset, comma-separated")
    parser.add_argument("--objects", type=int, default=5)
    parser.add_argument("--epochs", type=int, default=1)
    parser.add_argument("--root", default=os.path.join(tempfile.gettempdir(), "pantry-bench-stream"))
    args = parser.parse_args()
    root = Path(args.root)
    root.mkdir(parents=True, exist_ok=True)
    sizes = [int(s) for s in args.sizes.split(",")]
    print(f"load average before: {' / '.join(f'{x:.1f}' for x in os.getloadavg())}")
    peaks: dict[str, dict[int, int]] = {"false": {}, "true": {}}
    for graphs in sizes:
        data = generate(root, graphs, args.objects)
        disk = sum(f.stat().st_size for f in data.rglob("*.parquet"))
        rows = {}
        for stream in ("false", "true"):
            out = root / f"run_{graphs}_{stream}"
            got = train(data, out, stream, args.epochs)
            rows[stream] = (out / "metrics.parquet").read_bytes()
            peaks[stream][graphs] = got["peak_rss"]
            print(
                f"{graphs} states ({got['nodes']} nodes, {disk / 2**20:.0f} MiB of Parquet) stream={stream}: "
                f"read {got['read_s']:.1f} s ({got['nodes'] / got['read_s']:.0f} nodes rows/s), "
                f"epoch {got['epoch_s']:.1f} s ({got['train_states'] / got['epoch_s']:.0f} training states/s), "
                f"peak RSS {got['peak_rss'] / 2**20:.0f} MiB"
            )
        same = rows["false"] == rows["true"]
        print(f"{graphs} states: metrics.parquet the same bytes streamed and whole: {same}")
        if not same:
            sys.exit(1)
    if len(sizes) > 1:
        lo, hi = min(sizes), max(sizes)
        for stream, peak in peaks.items():
            slope = (peak[hi] - peak[lo]) / (hi - lo)
            at_2m = peak[hi] + slope * (2_000_000 - hi)
            print(
                f"stream={stream}: peak RSS grows {slope:.0f} bytes per state from {lo} to {hi}; "
                f"extrapolated to 2M states: {at_2m / 2**30:.2f} GiB"
            )
    print(f"load average after: {' / '.join(f'{x:.1f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
