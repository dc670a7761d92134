#!/usr/bin/env bash
# Submits a campaign as a Slurm job array of SHARDS tasks plus a merge job that runs once
# every shard succeeded:
#
#   scripts/slurm-submit.sh [SBATCH OPTIONS... --] SHARDS SCENARIO OUT_ROOT [run flags...]
#   e.g. scripts/slurm-submit.sh 16 scenarios/paper-mc.toml results/paper-mc --plants 1000000
#        EDFJ_CPUS_PER_TASK=32 scripts/slurm-submit.sh --partition=compute --account=proj -- \
#          16 scenarios/paper-mc.toml results/paper-mc --plants 1000000 --backend cpu
#
# SBATCH OPTIONS (up to `--`) go to both submissions, the array and the merge job (partition,
# account, qos, time limit...), after this script's own, so they override them; so do sbatch's
# SBATCH_* environment variables (SBATCH_PARTITION, SBATCH_ACCOUNT, SBATCH_TIMELIMIT...).
#
#   EDFJ_CPUS_PER_TASK  CPUs of each array task (default 16), also its --threads; the script
#                       refuses a count larger than the largest node in `sinfo`.
#   EDFJ_MC             the edfj-mc binary (default: edfj-mc on PATH), resolved here to an
#                       absolute path and exported, so the jobs run this very binary.
#
# Logs: OUT_ROOT/logs/edfj-mc-<array job>_<task>.log (appended to across requeues) and
# OUT_ROOT/logs/merge-<job>.log. The merged campaign lands in OUT_ROOT/merged; `edfj-mc merge`
# refuses missing or duplicate plants and shards of different scenarios. If a task fails, the
# merge job is cancelled (--kill-on-invalid-dep=yes) instead of pending forever. Prints the job
# ids: `array job A (S shards) and merge job M`.
set -euo pipefail
die() {
  echo "slurm-submit.sh: $*" >&2
  exit 2
}
opts=()
if [[ ${1:-} == -* ]]; then
  while (($#)) && [[ $1 != -- ]]; do
    case $1 in
    -c | -c* | --cpus-per-task | --cpus-per-task=*) die "$1: set EDFJ_CPUS_PER_TASK instead (it also sets --threads)" ;;
    -a | -a* | --array | --array=* | -d | -d* | --dependency | --dependency=*) die "$1: set by this script" ;;
    esac
    opts+=("$1")
    shift
  done
  (($#)) || die "sbatch options must end with --"
  shift
fi
usage="usage: slurm-submit.sh [SBATCH OPTIONS... --] SHARDS SCENARIO OUT_ROOT [run flags...]"
(($# >= 3)) || die "$usage"
shards=$1 scenario=$2 root=$3
shift 3
[[ $shards =~ ^[1-9][0-9]*$ ]] || die "SHARDS=\`$shards\`: expected a positive number"
cpus=${EDFJ_CPUS_PER_TASK:-16}
[[ $cpus =~ ^[1-9][0-9]*$ ]] || die "EDFJ_CPUS_PER_TASK=\`$cpus\`: expected a positive number"
[[ -f $scenario ]] || die "$scenario: no such scenario file"

bin=${EDFJ_MC:-edfj-mc}
if [[ $bin != */* ]]; then
  bin=$(command -v "$bin") || die "edfj-mc is not on PATH; set EDFJ_MC to the binary's path"
fi
bin=$(realpath -e -- "$bin" 2>/dev/null) || die "EDFJ_MC=${EDFJ_MC:-}: no such file"
[[ -x $bin ]] || die "$bin: not executable"
export EDFJ_MC=$bin

# A task asking for more CPUs than any node has would stay pending forever. (-e: exact CPU
# counts, not the minimum of a group followed by "+".)
if largest=$(timeout 30 sinfo -h -e -o %c 2>/dev/null | sort -n | tail -1) && [[ $largest =~ ^[0-9]+$ ]]; then
  ((cpus <= largest)) ||
    die "EDFJ_CPUS_PER_TASK=$cpus, but the largest node has $largest CPUs; set EDFJ_CPUS_PER_TASK=$largest or less"
fi

mkdir -p "$root/logs"
root=$(cd "$root" && pwd)
scenario=$(realpath -e -- "$scenario")
here=$(cd "$(dirname "$0")" && pwd)

array=$(sbatch --parsable --array="0-$((shards - 1))" --cpus-per-task="$cpus" \
  --output="$root/logs/%x-%A_%a.log" "${opts[@]}" \
  "$here/slurm-campaign.sbatch" "$scenario" "$root" "$@")
array=${array%%;*}
merge_cmd=$(printf '%q ' "$bin" merge)
for ((s = 0; s < shards; s++)); do
  merge_cmd+=$(printf '%q ' "$root/shard-$(printf %04d "$s")")
done
merge_cmd+=$(printf '%q ' --out "$root/merged")
merge=$(sbatch --parsable --dependency="afterok:$array" --kill-on-invalid-dep=yes \
  --job-name=edfj-mc-merge --output="$root/logs/merge-%j.log" "${opts[@]}" \
  --wrap "$merge_cmd") ||
  die "array job $array was submitted but its merge job was not; merge by hand once it is done: $merge_cmd"
merge=${merge%%;*}
echo "submitted array job $array ($shards shards) and merge job $merge into $root/merged"
