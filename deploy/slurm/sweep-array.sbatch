#!/bin/bash
# The sweep as a Slurm job array: task i runs shard i+1 of N (plant sweep --shard), into
# $SWEEP_OUT/shard-i. Submit it, then the merge once every task has ended well:
#
#   jid=$(sbatch --parsable --array=0-15 deploy/slurm/sweep-array.sbatch)
#   sbatch --dependency=afterok:$jid deploy/slurm/sweep-merge.sbatch
#
# A task that failed or was cancelled is run again alone, with the same shard: N is then
# given (the array of one task would say 1):
#
#   sbatch --array=5 --export=ALL,SWEEP_SHARDS=16 deploy/slurm/sweep-array.sbatch
#
# Environment (sbatch passes the submitting shell's): SWEEP_SPEC (default: default),
# SWEEP_OUT (default: sweep, relative to the submit directory), SWEEP_SHARDS (default: the
# array's task count), PLANT (default: plant on the PATH).
#SBATCH --job-name=plant-sweep
#SBATCH --array=0-15
#SBATCH --cpus-per-task=4
#SBATCH --output=plant-sweep-%A_%a.out
set -euo pipefail
spec=${SWEEP_SPEC:-default}
out=${SWEEP_OUT:-sweep}
shards=${SWEEP_SHARDS:-${SLURM_ARRAY_TASK_COUNT:?not a job array task: submit with sbatch --array}}
task=${SLURM_ARRAY_TASK_ID:?not a job array task: submit with sbatch --array}
exec "${PLANT:-plant}" sweep --spec "$spec" --jobs "${SLURM_CPUS_PER_TASK:-1}" \
  --shard "$((task + 1))/$shards" --out "$out/shard-$task"
