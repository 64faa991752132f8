#!/usr/bin/env bash
# Array job: shard $SLURM_ARRAY_TASK_ID of $SLURM_ARRAY_TASK_COUNT extracts the local features of
# its slice of the images into the shared index folder (docs/scale.md). Submit with
#   sbatch --array=0-$((N-1)) index-shards.sbatch DATASET INDEX [index flags...]
# or use submit-index.sh, which also submits the job that finishes the index.
#SBATCH --job-name=underloc-index-shard
#SBATCH --cpus-per-task=1
set -euo pipefail
dataset=$1 index=$2
shift 2
exec "${UNDERLOC:-underloc}" index --dataset "$dataset" --out "$index" --quiet --threads 1 \
  --shard "$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT" "$@"
