#!/usr/bin/env bash
# How wide `dvc exp show` is: clone this repository at REV into a scratch folder, run
# `dvc exp run -S profile=smoke` there and count the columns of `dvc exp show --csv`, by kind.
#
#     bash scripts/dvc_exp_columns.sh REV [SCRATCH]     # e.g. REV=HEAD; run from the repository
#
# Uses the pantry on PATH (or .venv/bin's); DVC's analytics are off and its site cache lives
# beside the scratch clone. The smoke profile takes about 2 CPU minutes.
set -euo pipefail
rev=${1:?usage: dvc_exp_columns.sh REV [SCRATCH]}
root=$(git rev-parse --show-toplevel)
dir=${2:-$(mktemp -d)/repo}
rm -rf "$dir"
git clone -q "$root" "$dir"
git -C "$dir" checkout -q "$rev"
export DVC_NO_ANALYTICS=1 PANTRY_CONFIG_DIR="$dir/conf" PATH="$root/.venv/bin:$PATH" OMP_NUM_THREADS=1
cd "$dir"
dvc config --local core.site_cache_dir "$dir.site"
dvc config --local core.analytics false
dvc exp run -S profile=smoke -n smoke > "$dir.log" 2>&1 || { tail -20 "$dir.log"; exit 1; }
dvc exp show --no-pager --csv > "$dir.csv"
dvc exp show --no-pager --json > "$dir.json"
python3 - "$dir.csv" "$dir.json" <<'PY'
import csv, json, sys

header = next(csv.reader(open(sys.argv[1])))
kinds = {"metrics": set(), "params": set(), "deps": set()}


def leaves(prefix, value):
    if isinstance(value, dict):
        return set().union(*(leaves(f"{prefix}{k}.", v) for k, v in value.items())) if value else set()
    return {prefix[:-1]}


def visit(data):
    for kind in ("metrics", "params"):
        for file, content in (data.get(kind) or {}).items():
            kinds[kind] |= {f"{file}:{leaf}" for leaf in leaves("", content.get("data") or {})}
    kinds["deps"] |= set(data.get("deps") or {})


for row in json.load(open(sys.argv[2])):
    visit(row.get("data") or {})
    for experiment in row.get("experiments") or []:
        for revision in experiment.get("revs") or []:
            visit(revision.get("data") or {})
counts = {kind: len(names) for kind, names in kinds.items()}
print(f"dvc exp show --csv: {len(header)} columns; by dvc exp show --json: {counts}")
PY
