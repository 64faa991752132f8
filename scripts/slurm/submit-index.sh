#!/usr/bin/env bash
# Submits a sharded index build: an array job of N shards and a job that finishes the index once
# all of them succeeded. Prints the finishing job's id.
#   scripts/slurm/submit-index.sh N DATASET INDEX [index flags...]
# Extra sbatch options (partition, account, time) go in $SBATCH_OPTIONS, e.g. "-p short -t 2:00:00".
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
n=$1
shift
# shellcheck disable=SC2086
array=$(sbatch --parsable ${SBATCH_OPTIONS:-} --array=0-$((n - 1)) "$here/index-shards.sbatch" "$@")
# shellcheck disable=SC2086
sbatch --parsable ${SBATCH_OPTIONS:-} --dependency=afterok:"${array%%;*}" "$here/index-finish.sbatch" "$@"
