#!/bin/bash
#SBATCH --job-name=sweep
#SBATCH --array=0-15
#SBATCH --cpus-per-task=4
#SBATCH --mem=8G
#SBATCH --time=02:00:00
# A sweep as a Slurm job array: array task K runs shard K of N (N = the array's task
# count, 16 here) into OUT/shard-K. Usage: sbatch sweep-array.sh SWEEP.toml OUT
set -euo pipefail
sweep="${1:?usage: sbatch sweep-array.sh SWEEP.toml OUT}"
out="${2:?usage: sbatch sweep-array.sh SWEEP.toml OUT}"
exec harvest-twin sweep "$sweep" --out "$out/shard-$SLURM_ARRAY_TASK_ID" \
  --shard auto --jobs "${SLURM_CPUS_PER_TASK:-1}" --quiet
