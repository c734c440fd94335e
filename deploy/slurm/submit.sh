#!/bin/bash
# Submits a campaign as an N-task Slurm job array plus the merge job that
# runs after all of it has succeeded (and is cancelled if any task fails).
#   deploy/slurm/submit.sh CAMPAIGN.toml N OUTROOT [extra sbatch options...]
# Prints "ARRAY_JOB_ID MERGE_JOB_ID". The merged result lands in OUTROOT/merged.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
campaign=${1:?usage: submit.sh CAMPAIGN.toml N OUTROOT [sbatch options]}
n=${2:?usage: submit.sh CAMPAIGN.toml N OUTROOT [sbatch options]}
outroot=${3:?usage: submit.sh CAMPAIGN.toml N OUTROOT [sbatch options]}
shift 3
mkdir -p "$outroot"
campaign=$(cd "$(dirname "$campaign")" && pwd)/$(basename "$campaign")
outroot=$(cd "$outroot" && pwd)
array=$(sbatch --parsable --array="1-$n" --chdir="$outroot" "$@" "$here/shard.sbatch" "$campaign" "$outroot")
array=${array%%;*}
merge=$(sbatch --parsable --dependency="afterok:$array" --kill-on-invalid-dep=yes --chdir="$outroot" "$@" \
  "$here/merge.sbatch" "$outroot")
echo "$array ${merge%%;*}"
