#!/usr/bin/env bash
# A tiled bake through a real one-node Slurm (munge, slurmctld, slurmd started here and stopped
# by their pids), as crates/lpnn-cli/tests/slurm.rs runs it:
#
#   bash scripts/slurm_tiles_test.sh LPNN SCENE WORK
#
# 1. plans a 4-tile bake of SCENE; submits deploy/slurm/tiles.sbatch as an array job with
#    `sbatch --wait`, then deploy/slurm/merge.sbatch chained with --dependency=afterok;
# 2. bakes the same plan in a plain loop and merges it: the two layouts must be equal, timings
#    aside;
# 3. the fault test: the array again, tile 2's lpnn killed with SIGKILL mid-bake, the task
#    requeued (`scontrol requeue`); the merged layout must be the same again.
# Fails with a clear message when Slurm is missing or does not start. Needs `slurm-wlm` and
# `munge` (scripts/setup.sh installs them).
set -euo pipefail
if [ $# -ne 3 ]; then echo "usage: $0 LPNN SCENE WORK" >&2; exit 2; fi
LPNN=$(realpath "$1"); SCENE=$(realpath "$2"); WORK=$(realpath -m "$3")
here="$(cd "$(dirname "$0")/.." && pwd)"
# shellcheck source=scripts/slurm_local.sh
source "$here/scripts/slurm_local.sh"
slurm_up "$WORK"

cd "$WORK"
# Tiles of about a second each: long enough to be killed mid-bake.
"$LPNN" -q tiles plan --scene "$SCENE" --resolution 12 --samples 1024 --eps 64 --rt 0.7 \
  --tiles 2,2,1 --out plan.json > tiles.txt
n=$(cat tiles.txt)
[ "$n" = 4 ] || fail "the plan has $n tiles, not 4"
export LPNN PLAN="$WORK/plan.json"

# 1. The array job with --wait, then the merge chained after it.
export TILES="$WORK/slurm" OUT="$WORK/slurm.json"
array=$(sbatch --parsable --wait --array=0-3%2 --requeue --export=ALL -o "$WORK/log/tile-%A_%a.out" \
  "$here/deploy/slurm/tiles.sbatch") || fail "the array job failed: $(cat "$WORK"/log/tile-*.out)"
sbatch --wait --dependency="afterok:${array%%;*}" --export=ALL -o "$WORK/log/merge-%j.out" \
  "$here/deploy/slurm/merge.sbatch" >/dev/null || fail "the merge job failed: $(cat "$WORK"/log/merge-*.out)"
[ -s "$OUT" ] || fail "the merge job wrote no $OUT"

# 2. A plain loop over the same indices.
for i in 0 1 2 3; do "$LPNN" -q tiles bake --plan plan.json --index "$i" --out-dir loop; done
"$LPNN" -q tiles merge --plan plan.json --in loop --out loop.json

same() { # two merged layouts equal, timings and memory aside
  python3 - "$1" "$2" <<'PY'
import json, sys
def load(p):
    v = json.load(open(p))
    v["provenance"]["timings"] = None
    for t in v["provenance"]["method_details"]["tiles"]["tiles"]:
        t["timings"] = None
        t["peak_rss_bytes"] = None
    return v
a, b = load(sys.argv[1]), load(sys.argv[2])
if a != b:
    sys.exit(f"{sys.argv[1]} and {sys.argv[2]} differ")
PY
}
same slurm.json loop.json || fail "the Slurm merge differs from the loop's"
echo "slurm: the array job's merged layout equals the loop's"

# 3. The fault: tile 2's lpnn killed mid-bake, the task requeued.
export TILES="$WORK/fault" OUT="$WORK/fault.json"
job=$(sbatch --parsable --array=0-3 --requeue --export=ALL -o "$WORK/log/fault-%A_%a.out" \
  "$here/deploy/slurm/tiles.sbatch")
job=${job%%;*}
killed=""
for _ in $(seq 600); do
  for p in $(pgrep -x lpnn || true); do
    if tr '\0' '\n' < "/proc/$p/environ" 2>/dev/null | grep -qx "SLURM_ARRAY_TASK_ID=2" &&
      [ "$(tr '\0' '\n' < "/proc/$p/environ" | grep -x "SLURM_ARRAY_JOB_ID=$job")" ]; then
      sleep 0.3
      kill -9 "$p" && killed=$p
    fi
  done
  [ -n "$killed" ] && break
  sleep 0.05
done
[ -n "$killed" ] || fail "tile 2's task never ran"
[ ! -e "$TILES/tile-00002.lpnn-tile" ] ||
  fail "tile 2 was done before it was killed: the test did not kill it mid-bake"
echo "slurm: killed tile 2's lpnn (pid $killed) mid-bake"
for _ in $(seq 100); do
  state=$(scontrol show job "${job}_2" | grep -o 'JobState=[A-Z_]*' || true)
  case "$state" in *FAILED*|*COMPLETED*|*CANCELLED*) break ;; esac
  sleep 0.1
done
scontrol requeue "${job}_2" || fail "scontrol requeue ${job}_2 failed ($state)"
# A requeued job waits two minutes by default before it may start again; now.
scontrol update JobId="${job}_2" StartTime=now
for _ in $(seq 1200); do
  [ -z "$(squeue -h -j "$job" 2>/dev/null)" ] && break
  sleep 0.25
done
[ -z "$(squeue -h -j "$job")" ] || fail "the requeued array did not finish: $(squeue -j "$job")"
grep -q "attempt 2" "$WORK"/log/fault-*_2.out || fail "tile 2 did not run a second time"
"$LPNN" -q tiles merge --plan plan.json --in fault --out fault.json
same fault.json loop.json || fail "the merge after the kill differs from the loop's"
echo "slurm: after the kill and the requeue, the merged layout is the same"
