#!/bin/bash
# The sweep's shards merged into the unsharded result, once the array is done:
#
#   sbatch --dependency=afterok:<the array's job id> deploy/slurm/sweep-merge.sbatch
#
# plant sweep-merge refuses (exit 2) a shard missing, unfinished or of another spec or
# build: a partial map never passes for the whole. Environment as sweep-array.sbatch's.
#SBATCH --job-name=plant-sweep-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=plant-sweep-merge-%j.out
set -euo pipefail
spec=${SWEEP_SPEC:-default}
out=${SWEEP_OUT:-sweep}
exec "${PLANT:-plant}" sweep-merge --out "$out/$spec" "$out"/shard-*
