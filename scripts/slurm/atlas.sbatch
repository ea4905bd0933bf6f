#!/usr/bin/env bash
# Submit an atlas to Slurm: a job array of TASKS shards and a merge job that
# starts when every shard has ended well (afterok).
#
#   scripts/slurm/atlas.sbatch SPEC OUT [TASKS]
#
# Each array task runs `xtask atlas --spec SPEC --out OUT/shard-ID`; the atlas
# reads its slice from SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT. The merge
# job runs `xtask atlas-merge OUT/shard-* --out OUT`. Run it from the
# workspace root (the jobs start in the submission folder, so relative paths
# in SPEC resolve as they do on one machine). XTASK names the runner binary
# (default target/release/xtask: build it with `cargo build --release -p
# xtask` first; the jobs do not build). Extra sbatch options for both jobs:
# SBATCH_OPTS (e.g. "--partition=debug --time=30"); per-task threads:
# ATLAS_THREADS (default: the CPUs Slurm gave the task, else all cores).
# Prints the two job ids: ARRAY_ID MERGE_ID.
set -euo pipefail
if [ $# -lt 2 ] || [ $# -gt 3 ]; then
    echo "usage: $0 SPEC OUT [TASKS]" >&2
    exit 2
fi
spec=$1
out=$2
tasks=${3:-4}
xtask=${XTASK:-target/release/xtask}
case $tasks in
'' | *[!0-9]* | 0) echo "TASKS must be a whole number >= 1, got '$tasks'" >&2; exit 2 ;;
esac
if [ ! -x "$xtask" ]; then
    echo "no runner at $xtask: build it (cargo build --release -p xtask) or set XTASK" >&2
    exit 2
fi
if [ ! -f "$spec" ]; then
    echo "no atlas spec at $spec" >&2
    exit 2
fi
# check the spec here, before anything is queued
"$xtask" atlas --spec "$spec" --out "$out" --dry-run
mkdir -p "$out"
q() { printf '%q' "$1"; }
threads=${ATLAS_THREADS:+--threads $ATLAS_THREADS}
# shellcheck disable=SC2086
array=$(sbatch --parsable ${SBATCH_OPTS:-} --job-name=atlas \
    --array=0-$((tasks - 1)) --output="$out/slurm-%A_%a.txt" \
    --wrap="$(q "$xtask") atlas --spec $(q "$spec") --out $(q "$out")/shard-\$SLURM_ARRAY_TASK_ID --resume --quiet $threads")
array=${array%%;*}
# shellcheck disable=SC2086
merge=$(sbatch --parsable ${SBATCH_OPTS:-} --job-name=atlas-merge \
    --dependency=afterok:"$array" --output="$out/slurm-merge-%j.txt" \
    --wrap="$(q "$xtask") atlas-merge $(q "$out")/shard-* --out $(q "$out")")
merge=${merge%%;*}
echo "$array $merge"
