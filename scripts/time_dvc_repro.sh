#!/usr/bin/env bash
# Wall time of `dvc repro` from nothing, then of a second (no-op) one, for a profile:
#
#     bash scripts/time_dvc_repro.sh [paper|smoke]        (paper: ~15-30 min on 2 shared cores)
#
# In a scratch git + DVC repository made from this checkout (its tracked and new files), with
# dvc.yaml pointed at conf/profile/<profile>.yaml (paper: dvc.yaml as it is). Runs `dvc repro`
# under `nice -n 5` and prints the stages run, the wall times and `uptime` before and after
# (the machine is shared: the load average says how much of the wall time was ours).
set -euo pipefail
PROFILE="${1:-paper}"
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
WORK="$(mktemp -d /tmp/pantry-repro.XXXXXX)"
trap 'rm -rf "$WORK"' EXIT
export PATH="$ROOT/.venv/bin:$PATH" DVC_NO_ANALYTICS=1 GIT_AUTHOR_NAME=pantry GIT_AUTHOR_EMAIL=pantry@localhost
export GIT_COMMITTER_NAME=pantry GIT_COMMITTER_EMAIL=pantry@localhost
REPO="$WORK/pantry"
mkdir -p "$REPO"
(cd "$ROOT" && git ls-files -co --exclude-standard -z | xargs -0 cp --parents -t "$REPO")
rm -rf "$REPO/.dvc"
cd "$REPO"
export PANTRY_CONFIG_DIR="$REPO/conf"  # the stages read this repository's conf/
git init -q -b main && dvc init -q
# params.yaml as `dvc exp run -S profile=$PROFILE` composes it (then plain `dvc repro` runs it)
python -c "import os, sys; from dvc.utils.hydra import compose_and_dump; compose_and_dump('params.yaml', os.path.abspath('conf'), None, 'dvc_params', '', ['profile=' + sys.argv[1]])" "$PROFILE"
dvc config core.site_cache_dir "$WORK/dvc-site" && dvc config core.analytics false
git add -A && git commit -qm pantry

echo "profile $PROFILE: $(dvc stage list | wc -l) stages; pantry $(cd "$ROOT" && git describe --always --dirty)"
echo "before: $(uptime)"
start=$(date +%s.%N)
nice -n 5 dvc repro >"$WORK/repro.log" 2>&1 || { tail -30 "$WORK/repro.log"; exit 1; }
first=$(echo "$(date +%s.%N) - $start" | bc)
echo "after:  $(uptime)"
echo "dvc repro from nothing: $(printf '%.0f' "$first") s wall, $(grep -c "Running stage" "$WORK/repro.log") stages run"
start=$(date +%s.%N)
nice -n 5 dvc repro >"$WORK/again.log" 2>&1
again=$(echo "$(date +%s.%N) - $start" | bc)
echo "second dvc repro: $(printf '%.1f' "$again") s wall, $(grep -c "Running stage" "$WORK/again.log") stages run ($(tail -1 "$WORK/again.log"))"
