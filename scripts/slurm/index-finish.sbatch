#!/usr/bin/env bash
# The dependent job: trains the vocabulary (and PCA) and encodes, reusing every shard's feature
# file; the result is byte-identical to a single-machine `underloc index` (docs/scale.md).
#   sbatch --dependency=afterok:<array job id> index-finish.sbatch DATASET INDEX [index flags...]
#SBATCH --job-name=underloc-index-finish
set -euo pipefail
dataset=$1 index=$2
shift 2
exec "${UNDERLOC:-underloc}" index --dataset "$dataset" --out "$index" --quiet \
  --threads "${SLURM_CPUS_PER_TASK:-1}" "$@"
