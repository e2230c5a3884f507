#!/usr/bin/env bash
# Lighting scenarios, measured (#24): benches/src/bin/scenarios_study.rs bakes each case (generated
# day/night levels, cornell_box.glb and MixedLightingExample under two lightings, a generated
# 120k-triangle town by day and by night) once for both scenarios, places the same probe count
# jointly (each fold of the scenarios' costs and scores) and for each scenario alone, and
# measures every layout in both scenarios at the same evaluation points. Then the time rows
# again on their own (`--time-only`), so that no placement runs beside them. Puts the tables
# between the `scenarios` and `scenario-times` markers of docs/scenarios.md, and lpnn's rows
# between the `scenario-summary` markers of the README.
#
#   bash scripts/scenarios_study.sh      (SCENARIOS_TSV=FILE: the tables of an earlier run's output)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked -q -p lpnn-benches --bin scenarios_study
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
start=$(date +%s)
if [ -n "${SCENARIOS_TSV:-}" ]; then
  cp "$SCENARIOS_TSV" "$work/study.tsv"
  secs="${SCENARIOS_SECONDS:-?}"
else
  target/release/scenarios_study "$@" > "$work/study.tsv"
  target/release/scenarios_study --time-only "$@" | grep -v '^kind' > "$work/time.tsv"
  # The time rows of the quiet second run replace those of the first.
  grep -v '^time' "$work/study.tsv" > "$work/place.tsv"
  cat "$work/place.tsv" "$work/time.tsv" > "$work/study.tsv"
  secs=$(($(date +%s) - start))
fi
python3 scripts/scenarios_tables.py "$work/study.tsv" "$secs" "$(nproc)" "$work"
python3 scripts/splice.py scenarios "$work/scenarios.md" docs/scenarios.md
python3 scripts/splice.py scenario-times "$work/times.md" docs/scenarios.md
python3 scripts/splice.py scenario-summary "$work/summary.md" README.md
cat "$work/scenarios.md" "$work/times.md"
