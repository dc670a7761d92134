#!/usr/bin/env bash
# One shard of an edfj-mc campaign per Slurm array task. Slurm sets SLURM_ARRAY_TASK_ID and
# SLURM_ARRAY_TASK_COUNT, which `edfj-mc run` reads when no --shard is given, so every task
# runs plants ⌊sN/S⌋..⌊(s+1)N/S⌋. `--resume` makes a requeued task continue its finished
# chunks instead of starting over (on a fresh directory it simply starts).
#
#   sbatch --array=0-15 scripts/slurm-campaign.sbatch scenarios/paper-mc.toml results/paper-mc [run flags...]
#
# scripts/slurm-submit.sh submits this array and the merge job that follows it.
#SBATCH --job-name=edfj-mc
#SBATCH --cpus-per-task=16
#SBATCH --time=04:00:00
#SBATCH --requeue
#SBATCH --output=edfj-mc-%A_%a.log
set -euo pipefail
scenario=${1:?usage: slurm-campaign.sbatch SCENARIO OUT_ROOT [run flags...]}
root=${2:?usage: slurm-campaign.sbatch SCENARIO OUT_ROOT [run flags...]}
shift 2
bin=${EDFJ_MC:-edfj-mc}
exec "$bin" run "$scenario" --out "$root/shard-$(printf %04d "$SLURM_ARRAY_TASK_ID")" \
  --resume --threads "${SLURM_CPUS_PER_TASK:-0}" "$@"
