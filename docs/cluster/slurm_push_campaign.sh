#!/bin/bash
# A campaign as an ordinary Slurm job array: task I of N runs the cases k with k mod N = I into
# its own folder; a last job merges them. No coordinator: each case is determined by the sweep
# file and its index, so any task can be rerun (a complete case is skipped).
#
#   sbatch docs/cluster/slurm_push_campaign.sh
#   # when all tasks are done:
#   passive-impedance sweep merge shards/*/push_campaign --out results
#
#SBATCH --job-name=push_campaign
#SBATCH --array=0-7
#SBATCH --cpus-per-task=4
#SBATCH --time=00:30:00
#SBATCH --output=logs/push_campaign_%A_%a.out

set -euo pipefail
N=${SLURM_ARRAY_TASK_COUNT:-8}
I=${SLURM_ARRAY_TASK_ID}
passive-impedance sweep sweeps/push_campaign.ron \
    --shard "${I}/${N}" --jobs "${SLURM_CPUS_PER_TASK:-4}" --out "shards/${I}"
