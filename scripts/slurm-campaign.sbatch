#!/usr/bin/env bash
# One shard of an edfj-mc campaign per Slurm array task. Slurm sets SLURM_ARRAY_TASK_ID and
# SLURM_ARRAY_TASK_COUNT, which `edfj-mc run` reads when no --shard is given, so every task
# runs plants ⌊sN/S⌋..⌊(s+1)N/S⌋ into OUT_ROOT/shard-<s>. `--resume` makes a requeued task
# continue its finished chunks instead of starting over (on a fresh directory it simply starts).
#
#   sbatch --array=0-15 --cpus-per-task=8 scripts/slurm-campaign.sbatch scenarios/paper-mc.toml results/paper-mc [run flags...]
#
# scripts/slurm-submit.sh submits this array and the merge job that follows it. Options on
# sbatch's command line override the #SBATCH lines below (16 CPUs, 4 h, requeueable, log in the
# submission directory). The CPU backend runs one thread per allocated CPU
# (SLURM_CPUS_PER_TASK); a requeued task may land on a node of another size: the chunk size
# that `--resume` compares does not depend on the thread count.
# EDFJ_MC: the edfj-mc binary (default: edfj-mc on PATH); sbatch passes it from the submitting
# environment (unless --export says otherwise).
#SBATCH --job-name=edfj-mc
#SBATCH --cpus-per-task=16
#SBATCH --time=04:00:00
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=edfj-mc-%A_%a.log
set -euo pipefail
usage="usage: sbatch --array=0-<S-1> slurm-campaign.sbatch SCENARIO OUT_ROOT [run flags...]"
scenario=${1:?$usage}
root=${2:?$usage}
shift 2
: "${SLURM_ARRAY_TASK_ID:?not an array task; $usage}"
bin=${EDFJ_MC:-edfj-mc}
if ! command -v "$bin" >/dev/null; then
  echo "slurm-campaign.sbatch: $bin: not found on $(hostname) (set EDFJ_MC to the binary's path)" >&2
  exit 2
fi
echo "edfj-mc array task ${SLURM_ARRAY_JOB_ID:-?}_$SLURM_ARRAY_TASK_ID (restart ${SLURM_RESTART_COUNT:-0}) on $(hostname), ${SLURM_CPUS_PER_TASK:-all} CPUs, $(date -u +%FT%TZ)" >&2
exec "$bin" run "$scenario" --out "$root/shard-$(printf %04d "$SLURM_ARRAY_TASK_ID")" \
  --resume --threads "${SLURM_CPUS_PER_TASK:-0}" "$@"
