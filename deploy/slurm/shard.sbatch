#!/bin/bash
# One shard of a campaign, as a task of a Slurm job array.
#   sbatch --array=1-N deploy/slurm/shard.sbatch CAMPAIGN.toml OUTROOT
# Task K writes OUTROOT/shard-K; a requeued task resumes from its complete
# chunks. PLATOON (default: platoon on PATH) and PLATOON_ARGS (e.g.
# "--backend cpu --threads 8") may be set in the environment.
#SBATCH --job-name=platoon-shard
#SBATCH --output=platoon-shard-%A_%a.log
#SBATCH --requeue
set -euo pipefail
campaign=${1:?usage: sbatch --array=1-N shard.sbatch CAMPAIGN.toml OUTROOT}
outroot=${2:?usage: sbatch --array=1-N shard.sbatch CAMPAIGN.toml OUTROOT}
mkdir -p "$outroot"
# shellcheck disable=SC2086
exec "${PLATOON:-platoon}" campaign run "$campaign" --shard-from-env --resume \
  --out "$outroot/shard-${SLURM_ARRAY_TASK_ID}" ${PLATOON_ARGS:-}
