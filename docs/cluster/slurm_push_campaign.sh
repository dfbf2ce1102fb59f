#!/bin/bash
# A campaign as an ordinary Slurm job array: task I of N runs the cases k with k mod N = I of the
# sweep into shards/I/ of the folder sbatch was run from; a merge joins them. No coordinator: each
# case is determined by the sweep file and its index, so any task can be rerun (a complete case is
# skipped). From the repository's root (SWEEP defaults to sweeps/push_campaign.ron):
#
#   sbatch docs/cluster/slurm_push_campaign.sh [SWEEP]
#   # when all tasks are done (`squeue -j JOB` shows none; push_campaign is the sweep's name):
#   passive-impedance sweep merge shards/*/push_campaign --out results
#
# or let Slurm run the merge once every task has succeeded:
#
#   JOB=$(sbatch --parsable docs/cluster/slurm_push_campaign.sh)
#   sbatch --dependency=afterok:$JOB --wrap 'passive-impedance sweep merge shards/*/push_campaign --out results'
#
# Sizing: options on sbatch's command line override the #SBATCH lines below, e.g.
# `sbatch --array=0-31 --cpus-per-task=8 docs/cluster/slurm_push_campaign.sh`. --array=0-(N-1)
# makes N shards (from 0; `--array=0-31%4` runs at most 4 at once); each task runs
# --cpus-per-task threads, which must not exceed one node's CPUs (`sinfo -o '%n %c'`), else the
# array pends forever (reason PartitionConfig). To rerun only shard 3 of 8:
# `sbatch --array=3 --export=ALL,SHARDS=8 docs/cluster/slurm_push_campaign.sh`.
# The binary: $PASSIVE_IMPEDANCE, else passive-impedance on PATH (sbatch passes the environment).
# Each task's log: JOBNAME_JOB_TASK.out in the submission folder (Slurm opens it before the script
# starts, so its folder must exist: a task whose --output folder is missing fails silently).
#
#SBATCH --job-name=push_campaign
#SBATCH --array=0-7
#SBATCH --cpus-per-task=1
#SBATCH --time=00:30:00
#SBATCH --output=%x_%A_%a.out

set -euo pipefail
SWEEP=${1:-sweeps/push_campaign.ron}
I=${SLURM_ARRAY_TASK_ID:?not a Slurm array task: submit with sbatch}
N=${SHARDS:-${SLURM_ARRAY_TASK_COUNT}}
BIN=${PASSIVE_IMPEDANCE:-passive-impedance}
command -v "$BIN" >/dev/null ||
    { echo "slurm_push_campaign.sh: '$BIN' not found: set PASSIVE_IMPEDANCE or put passive-impedance on PATH" >&2; exit 1; }
((I < N)) || { echo "slurm_push_campaign.sh: task $I but $N shards: use --array=0-$((N - 1)) (or SHARDS=N)" >&2; exit 1; }
exec "$BIN" sweep "$SWEEP" --shard "$I/$N" --jobs "${SLURM_CPUS_PER_TASK:-1}" --out "shards/$I"
