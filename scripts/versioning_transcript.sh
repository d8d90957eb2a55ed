#!/usr/bin/env bash
# Run the commands of docs/versioning.md for real and write what they print to a Markdown
# transcript (docs/transcripts/versioning.md by default):
#
#     nice -n 5 bash scripts/versioning_transcript.sh [OUT.md]      (5 min on 2 quiet cores, 16 at load 4)
#
# In a scratch git repository made from this checkout (its tracked and new files), on the smoke
# profile, with a local directory as the DVC remote and a second clone that pulls from it. Every
# command is echoed with `$ ` and followed by its real output; nothing is typed in by hand. DVC's
# analytics are off and its site cache is in the scratch folder.
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
OUT="$(realpath -m "${1:-$ROOT/docs/transcripts/versioning.md}")"
BIN="$ROOT/.venv/bin"
WORK="$(mktemp -d /tmp/pantry-versioning.XXXXXX)"
trap 'rm -rf "$WORK"' EXIT
export PATH="$BIN:$PATH" DVC_NO_ANALYTICS=1 GIT_AUTHOR_NAME=pantry GIT_AUTHOR_EMAIL=pantry@localhost
export GIT_COMMITTER_NAME=pantry GIT_COMMITTER_EMAIL=pantry@localhost
BODY="$WORK/body.md"
: >"$BODY"

# `step CMD`: the command, then what it printed (stdout and stderr), in the transcript.
step() {
    printf '$ %s\n' "$*" >>"$BODY"
    bash -c "$*" >>"$BODY" 2>&1 || { echo "failed: $*" >&2; tail -20 "$BODY" >&2; exit 1; }
}
OPEN=0
section() {
    if [ "$OPEN" = 1 ]; then printf '```\n\n' >>"$BODY"; fi
    printf '## %s\n\n' "$1" >>"$BODY"
    if [ -n "$2" ]; then printf '%s\n\n' "$2" >>"$BODY"; fi
    printf '```console\n' >>"$BODY"
    OPEN=1
}
stages_run() { grep -o "Running stage '[^']*'" "$1" | sed "s/Running stage '\(.*\)'/\1/" | sort | tr '\n' ' '; }

# The scratch repository: this checkout's files, a fresh git history and a fresh DVC project.
REPO="$WORK/pantry"
mkdir -p "$REPO"
(cd "$ROOT" && git ls-files -co --exclude-standard -z | xargs -0 cp --parents -t "$REPO" 2>/dev/null || true)
rm -rf "$REPO/.dvc"
cd "$REPO"
# the installed `pantry` would read the checkout's conf/; the stages must read this repository's
export PANTRY_CONFIG_DIR="$REPO/conf"
git init -q -b main
dvc init -q
dvc config core.site_cache_dir "$WORK/dvc-site"
dvc config core.analytics false
git add -A && git commit -qm "pantry"

section "Set up: the smoke profile, a local directory remote" \
    "params.yaml is the smoke profile as \`dvc exp run -S profile=smoke\` composes it (DVC's Hydra composition)."
step "python -c \"import os; from dvc.utils.hydra import compose_and_dump; compose_and_dump('params.yaml', os.path.abspath('conf'), None, 'dvc_params', '', ['profile=smoke'])\""
step "dvc stage list | wc -l"
step "dvc remote add -d shared $WORK/remote"
step "git commit -qam 'dvc: smoke profile, shared remote' && git log --oneline | head -1"

section "Make a dataset version" "The first \`dvc repro\` runs every stage."
step "dvc repro"
cp "$BODY" "$WORK/first.log"
step "git add dvc.lock && git commit -qm 'data v1' && git tag data-v1"
step "dvc push"
step "sha256sum datasets/dvc/train/data/*.parquet | tee $WORK/v1.sha256"
step "dvc repro"
step "dvc status"

section "A new dataset version: one world value" "p_stack 0.35 → 0.6 in conf/world/table.yaml."
step "sed -i 's/^p_stack: .*/p_stack: 0.6/' conf/world/table.yaml && git diff --stat"
step "dvc status"
before=$(wc -l <"$BODY")
step "dvc repro"
tail -n +"$((before + 1))" "$BODY" >"$WORK/changed.log"
step "git add conf/world/table.yaml dvc.lock && git commit -qm 'data v2: p_stack 0.6' && git tag data-v2"
step "dvc push"
step "sha256sum datasets/dvc/train/data/*.parquet"

section "One value of the evaluation sets only" \
    "eval_graphs 40 → 20 in the profile: the evaluation sets and what reads them rerun, no training; then back."
step "sed -i 's/^eval_graphs: .*/eval_graphs: 20/' conf/profile/smoke.yaml && git diff --stat"
before=$(wc -l <"$BODY")
step "dvc repro | grep -E 'Running stage'"
tail -n +"$((before + 1))" "$BODY" >"$WORK/eval-only.log"
step "git checkout HEAD -- conf/profile/smoke.yaml dvc.lock && dvc checkout -q && dvc status"

section "List versions" ""
step "git tag -l 'data-*'"
step "git log --oneline -- dvc.lock"
step "dvc ls . datasets/dvc --rev data-v1 --dvc-only -R | head -20"
step "dvc metrics diff data-v1 data-v2 --md | head -20"

section "Get an old version back, byte for byte" \
    "Into the workspace from DVC's cache, checked against the sums printed after \`data v1\`; then beside it with \`dvc get\`."
step "git checkout data-v1 -- dvc.lock conf/world/table.yaml && dvc checkout"
step "sha256sum -c $WORK/v1.sha256"
step "dvc status"
step "git checkout HEAD -- dvc.lock conf/world/table.yaml && dvc checkout && dvc status"
step "dvc get . datasets/dvc/train --rev data-v1 -o $WORK/train-v1 && cd $WORK/train-v1 && sed 's#datasets/dvc/train/##' $WORK/v1.sha256 | sha256sum -c"

section "Share through the remote" "Someone else's clone pulls data-v2 and has nothing to rerun."
step "git clone -q $REPO $WORK/theirs && cd $WORK/theirs && dvc config --local core.site_cache_dir $WORK/dvc-site-theirs && dvc pull | tail -3"
step "cd $WORK/theirs && dvc status"
step "cd $WORK/theirs && PANTRY_CONFIG_DIR=$WORK/theirs/conf dvc repro"
step "cd $WORK/theirs && sha256sum datasets/dvc/train/data/*.parquet"

section "Compare experiments" \
    "Two experiments on top of data-v2 (more epochs; more epochs on a 5x larger training set, which reruns generate too), the workspace reset between them, then one table."
step "dvc exp run -S conf/profile/smoke.yaml:epochs=30 -n epochs30 | grep -E 'Running stage|Ran experiment'"
step "git checkout HEAD -- conf/profile/smoke.yaml dvc.lock && dvc checkout -q && git status --short && dvc status"
step "dvc exp run -S conf/profile/smoke.yaml:epochs=30 -S conf/profile/smoke.yaml:train_graphs=600 -n graphs600 | grep -E 'Running stage|Ran experiment'"
step "dvc exp show --md --no-pager --drop '.*' --keep 'Experiment|^epochs|^train_graphs|runs/dvc/train/gnn_s0/metrics.json:test_accuracy|runs/dvc/eval/gnn_s0/metrics.json:mean_accuracy|runs/dvc/rollout/masked_n5/metrics.json:success_rate'"
step "dvc exp show --md --no-pager --drop '.*' --keep 'Experiment|runs/dvc/train/.*_s0/metrics.json:test_accuracy'"
step "dvc metrics diff data-v1 --md | head -12"
step "dvc plots diff data-v1 -o $WORK/plots | tail -1 && ls $WORK/plots"
step "python -c 'import json; print(json.load(open(\"runs/dvc/eval/gnn_s0/provenance.json\"))[\"experiment\"])'"
printf '```\n' >>"$BODY"

# The header: what ran, where, and which stages the one-value change reran.
mkdir -p "$(dirname "$OUT")"
{
    printf '# Versioning transcript\n\n'
    printf 'The commands of [docs/versioning.md](../versioning.md), run for real by\n'
    printf '`bash scripts/versioning_transcript.sh` on %s (pantry %s, %s, %s) in a scratch git\n' \
        "$(date -u +%Y-%m-%dT%H:%MZ)" "$(cd "$ROOT" && git describe --always --dirty)" "$(dvc --version | sed 's/^/dvc /')" "$(python --version)"
    printf 'repository made from the checkout, on the smoke profile. Everything below `$` is what the\n'
    printf 'command printed. Scratch paths are shown as `$WORK`.\n\n'
    printf -- '- first `dvc repro`: %s stages ran\n' "$(stages_run "$WORK/first.log" | wc -w)"
    printf -- '- after p_stack 0.35 → 0.6, `dvc repro` reran %s stages: `%s`\n' \
        "$(stages_run "$WORK/changed.log" | wc -w)" "$(stages_run "$WORK/changed.log" | sed "s/ $//")"
    printf '  (every stage is downstream of the world: train of the training set, evaluate of both sets,\n'
    printf '  rollout of the training set and the checkpoint, report of the runs)\n'
    printf -- '- after eval_graphs 40 → 20, `dvc repro` reran %s stages: `%s`\n\n' \
        "$(stages_run "$WORK/eval-only.log" | wc -w)" "$(stages_run "$WORK/eval-only.log" | sed "s/ $//")"
    sed "s#$WORK#\$WORK#g" "$BODY"
} >"$OUT.tmp"
mv "$OUT.tmp" "$OUT"
echo "wrote $OUT"
