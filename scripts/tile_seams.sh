#!/usr/bin/env bash
# Seams of tiled bakes, measured (#23): benches/src/bin/tile_seams.rs plans each scene in 2 x 2
# and 4 x 4 tiles at R_t 0.5 and 0.9, bakes and merges them, and compares the merged layout with
# a single-machine layout of the same probe count at the same evaluation points. Puts the table
# between the `seams` markers of docs/tiles.md.
#
#   bash scripts/tile_seams.sh            (--quick: one small scene; SEAMS_TSV=FILE: the table
#                                          of an earlier run's output instead of a new run)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked -q -p lpnn-benches --bin tile_seams
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
start=$(date +%s)
if [ -n "${SEAMS_TSV:-}" ]; then
  cp "$SEAMS_TSV" "$work/seams.tsv"
  secs="${SEAMS_SECONDS:-?}"
else
  target/release/tile_seams "$@" > "$work/seams.tsv"
  secs=$(($(date +%s) - start))
fi
python3 - "$work/seams.tsv" "$secs" "$(nproc)" > "$work/seams.md" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1]), delimiter="\t"))
print(f"`scripts/tile_seams.sh` ({sys.argv[2]} s on {sys.argv[3]} cores). Display error, percent, at the same")
print("1024 evaluation points for both layouts; *border*: the points within one halo of an inner")
print("tile border; *ratio*: merged / single. *compute*: the tiles' classification, radiance,")
print("features and placement, summed, against the single bake's.")
print()
print("| scene | triangles | tiles | halo | R_t | free | probes | single | merged | ratio | border EPs | border single / merged | elsewhere single / merged | compute tiles / single |")
print("| --- | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
for r in rows:
    inner = "-" if r["border_eps"] == "1024" else f'{r["single_inner"]} / {r["merged_inner"]}'
    print(f'| {r["scene"]} | {r["triangles"]} | {r["tiles"]} | {r["halo"]} | {r["rt"]} | {r["free"]} | {r["probes"]} | {r["single"]} | {r["merged"]} | {float(r["ratio"]):.3f}x | {r["border_eps"]} | {r["single_border"]} / {r["merged_border"]} | {inner} | {r["overhead"]}x |')
PY
python3 scripts/splice.py seams "$work/seams.md" docs/tiles.md
cat "$work/seams.md"
