#!/usr/bin/env bash
# Submits a campaign as a Slurm job array of SHARDS tasks plus a merge job that runs once
# every shard succeeded:
#
#   scripts/slurm-submit.sh SHARDS SCENARIO OUT_ROOT [run flags...]
#   e.g. scripts/slurm-submit.sh 16 scenarios/paper-mc.toml results/paper-mc --plants 1000000
#
# The merged campaign lands in OUT_ROOT/merged; `edfj-mc merge` refuses missing or duplicate
# plants and shards of different scenarios. Set EDFJ_MC to the binary's path if it is not on PATH.
set -euo pipefail
shards=${1:?usage: slurm-submit.sh SHARDS SCENARIO OUT_ROOT [run flags...]}
scenario=${2:?scenario}
root=${3:?output root}
shift 3
here=$(cd "$(dirname "$0")" && pwd)
bin=${EDFJ_MC:-edfj-mc}
mkdir -p "$root"
array=$(sbatch --parsable --array="0-$((shards - 1))" "$here/slurm-campaign.sbatch" "$scenario" "$root" "$@")
sbatch --parsable --dependency="afterok:$array" --job-name=edfj-mc-merge \
  --output="$root/merge-%j.log" \
  --wrap "\"$bin\" merge \"$root\"/shard-* --out \"$root/merged\"" >/dev/null
echo "submitted array job $array ($shards shards) and its merge into $root/merged"
