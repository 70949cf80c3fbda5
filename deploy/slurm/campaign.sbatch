#!/usr/bin/env bash
# A ttfs campaign as a Slurm job array: one shard per array task, then a merge.
#
#   jobid=$(sbatch --parsable deploy/slurm/campaign.sbatch)
#   sbatch --dependency=afterok:$jobid --array= --cpus-per-task=1 deploy/slurm/campaign.sbatch merge
#
# Each task runs `plant-sim campaign run` on its shard: plant-sim reads SLURM_ARRAY_TASK_ID
# (less SLURM_ARRAY_TASK_MIN) of SLURM_ARRAY_TASK_COUNT, and uses every CPU of the task. The
# merge writes the same samples.jsonl and summary.json as one unsharded run would. Run it
# from the workspace (or set PLANT_SIM); SPEC and OUT override the defaults below.
#SBATCH --job-name=ttfs-campaign
#SBATCH --array=0-7
#SBATCH --cpus-per-task=4
#SBATCH --time=00:20:00
#SBATCH --output=ttfs-campaign-%A_%a.log
set -euo pipefail
PLANT_SIM=${PLANT_SIM:-target/release/plant-sim}
SPEC=${SPEC:-campaigns/dispersed.toml}
OUT=${OUT:-out/campaign}

if [ "${1:-run}" = merge ]; then
    "$PLANT_SIM" campaign merge --out "$OUT/merged" "$OUT"/shard-*
    exit
fi
: "${SLURM_ARRAY_TASK_ID:?submit with sbatch (an array job), or run plant-sim campaign run directly}"
mkdir -p "$OUT"
exec "$PLANT_SIM" campaign run --spec "$SPEC" --out "$OUT/shard-$SLURM_ARRAY_TASK_ID" \
    --jobs "${SLURM_CPUS_PER_TASK:-1}"
