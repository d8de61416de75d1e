#!/usr/bin/env bash
# Runs the tasks of a Slurm manifest (`mirl sweep --emit-slurm DIR`) on this machine, JOBS at a
# time with one thread each, without Slurm: the way the long committed grids were run on 2 cores.
#   scripts/run-tasks.sh MIRL DIR [JOBS] [ORDER]
# MIRL: the mirl binary (copy it first if you rebuild while tasks run); DIR: the --emit-slurm
# directory; JOBS: tasks at once (default 2); ORDER: a file of task indices, one per line, in the
# order to run them (default every task of DIR/manifest.jsonl in manifest order). Each task logs
# to DIR/logs/task-<i>.log and appends "<time> task <i> rc <code>" to DIR/done.txt. Finished runs
# are skipped (`mirl run-task` finds their result), so rerunning after a stop resumes; re-emit
# the manifest first to drop what finished. Then `mirl report RESULTS`.
set -euo pipefail
mirl="$(realpath "$1")"
dir="$(realpath "$2")"
jobs="${3:-2}"
order="${4:-}"
mkdir -p "$dir/logs"
if [ -z "$order" ]; then
    order="$dir/order.all"
    seq 0 $(($(wc -l < "$dir/manifest.jsonl") - 1)) > "$order"
fi
export RAYON_NUM_THREADS=1 MIRL="$mirl" DIR="$dir"
xargs -P "$jobs" -I{} sh -c '"$MIRL" run-task --manifest "$DIR/manifest.jsonl" --index {} \
    > "$DIR/logs/task-{}.log" 2>&1; echo "$(date +%T) task {} rc $?" >> "$DIR/done.txt"' < "$order"
