#!/bin/bash
# Submits a plan's tiles as a Slurm array job and the merge chained after it.
#
#   bash deploy/slurm/submit.sh PLAN TILES OUT [PARALLEL]
#
# PLAN: the plan file; TILES: the folder of the tile files; OUT: the merged layout; PARALLEL:
# tasks at once (default 16). Prints the two job ids. Extra sbatch options (partition,
# account, time) go in SBATCH_* variables, which sbatch reads itself. WAIT=1 returns only when
# the merge is done (its status is the merge's). EVAL=1 measures the merged layout.
set -euo pipefail
if [ $# -lt 3 ]; then
  echo "usage: $0 PLAN TILES OUT [PARALLEL]" >&2
  exit 2
fi
PLAN=$(realpath "$1"); TILES=$(realpath -m "$2"); OUT=$(realpath -m "$3"); PARALLEL="${4:-16}"
LPNN="${LPNN:-lpnn}"
here="$(cd "$(dirname "$0")" && pwd)"
# The number of tiles: the last line of `lpnn tiles status`, "0 of N tiles done".
n=$("$LPNN" tiles status --plan "$PLAN" --in "$TILES" | tail -n 1 | awk '{print $3}')
export PLAN TILES OUT LPNN
array=$(sbatch --parsable --array="0-$((n - 1))%$PARALLEL" --requeue --export=ALL "$here/tiles.sbatch")
echo "tiles: job ${array%%;*} ($n tasks, $PARALLEL at once)"
wait=()
if [ -n "${WAIT:-}" ]; then wait=(--wait); fi
merge=$(sbatch --parsable "${wait[@]}" --dependency="afterok:${array%%;*}" --export=ALL "$here/merge.sbatch")
echo "merge: job ${merge%%;*}"
