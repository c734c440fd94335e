#!/bin/bash
# Merges the shards of a campaign once the whole array has succeeded.
#   sbatch --dependency=afterok:ARRAY_JOB --kill-on-invalid-dep=yes deploy/slurm/merge.sbatch OUTROOT
#SBATCH --job-name=platoon-merge
#SBATCH --output=platoon-merge-%j.log
set -euo pipefail
outroot=${1:?usage: sbatch merge.sbatch OUTROOT}
shopt -s nullglob
shards=("$outroot"/shard-*)
[ ${#shards[@]} -gt 0 ] || { echo "no shards under $outroot" >&2; exit 2; }
exec "${PLATOON:-platoon}" campaign merge "${shards[@]}" --out "$outroot/merged"
