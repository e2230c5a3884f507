#!/bin/bash
# One tile of an lpnn plan per array task. Submit through submit.sh, or by hand:
#
#   sbatch --array=0-$((N - 1))%P --export=ALL,PLAN=/shared/plan.json,TILES=/shared/tiles \
#       deploy/slurm/tiles.sbatch
#
# N is the number `lpnn tiles plan` printed, P how many run at once. The task's index comes
# from SLURM_ARRAY_TASK_ID. A task that is requeued (node failure, preemption, `scontrol
# requeue`) bakes its tile again from the start; a tile whose file is already done is left as
# it is, so requeues and reruns are safe. PLAN, TILES and the scene must be on storage every
# node sees.
#SBATCH --job-name=lpnn-tiles
#SBATCH --requeue
#SBATCH --cpus-per-task=2
#SBATCH --output=lpnn-tiles-%A_%a.out
set -euo pipefail
: "${PLAN:?set PLAN to the plan file (lpnn tiles plan --out)}"
: "${TILES:?set TILES to the folder of the tile files}"
LPNN="${LPNN:-lpnn}"
echo "tile ${SLURM_ARRAY_TASK_ID} (attempt $((${SLURM_RESTART_COUNT:-0} + 1))) on $(hostname)"
exec "$LPNN" -q --threads "${SLURM_CPUS_PER_TASK:-1}" tiles bake --plan "$PLAN" --out-dir "$TILES"
