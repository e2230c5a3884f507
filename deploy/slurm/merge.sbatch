#!/bin/bash
# The merge of an lpnn plan's tiles into one layout, after the array job (submit.sh chains
# it with --dependency=afterok, so it runs only when every tile succeeded):
#
#   sbatch --dependency=afterok:ARRAY_JOB_ID \
#       --export=ALL,PLAN=/shared/plan.json,TILES=/shared/tiles,OUT=/shared/layout.glb \
#       deploy/slurm/merge.sbatch
#
# EVAL=1 also measures the merged layout over the whole world (it loads the scene).
#SBATCH --job-name=lpnn-merge
#SBATCH --cpus-per-task=2
#SBATCH --output=lpnn-merge-%j.out
set -euo pipefail
: "${PLAN:?set PLAN to the plan file}"
: "${TILES:?set TILES to the folder of the tile files}"
: "${OUT:?set OUT to the layout to write (.glb or .json)}"
LPNN="${LPNN:-lpnn}"
args=(-q --threads "${SLURM_CPUS_PER_TASK:-1}" tiles merge --plan "$PLAN" --in "$TILES" --out "$OUT")
if [ -n "${EVAL:-}" ]; then args+=(--eval); fi
exec "$LPNN" "${args[@]}"
