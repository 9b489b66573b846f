#!/bin/bash
#SBATCH --job-name=sweep-merge
#SBATCH --cpus-per-task=1
#SBATCH --time=00:10:00
# Joins the shards that sweep-array.sh wrote under OUT into OUT/all.
# Usage: sbatch --dependency=afterany:ARRAY_JOB_ID sweep-merge.sh OUT
set -euo pipefail
out="${1:?usage: sbatch sweep-merge.sh OUT}"
exec harvest-twin sweep-merge "$out/all" "$out"/shard-*
