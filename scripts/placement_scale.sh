#!/usr/bin/env bash
# The default placement's scaling table (README, "Placement at scale"): bakes a generated flat
# at lattice resolutions from about 1k to 1M free candidates and places each with the default
# method (`lpnn+polish`) in a process of its own, so that each peak memory is its own. Prints
# a Markdown table (free candidates, placement seconds, peak memory during the placement,
# display error) and the exponent of a least-squares fit of log(time) on log(candidates) from
# 10k up. Release build; about 10 minutes on 2 cores, most of it the 1M bake.
#
#   scripts/placement_scale.sh [RESOLUTION...]   (default: 20 41 69 91 106 145 196)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked -q -p lpnn-benches --bin placement_scale
bin=target/release/placement_scale
res=("$@")
[ ${#res[@]} -gt 0 ] || res=(20 41 69 91 106 145 196)
rows=$(mktemp)
trap 'rm -f "$rows"' EXIT
for r in "${res[@]}"; do
    # 16 directions a probe: the bake's noise does not change the placement's work.
    "$bin" flat "$r" 16 0.9 lpnn+polish 2>/dev/null | tail -n 1 >>"$rows"
done
echo "| free candidates | kept | placement (s) | peak memory (MB) | display error |"
echo "| ---: | ---: | ---: | ---: | ---: |"
awk -F'\t' '{ printf "| %d | %d | %.2f | %.0f | %.2f%% |\n", $3, $4, $5, $6, $7 }' "$rows"
awk -F'\t' '$3 >= 10000 { x = log($3); y = log($5); n++; sx += x; sy += y; sxx += x * x; sxy += x * y }
    END { if (n > 1) printf "\nTime grows as candidates^%.2f (least squares from 10k up, %d sizes).\n", (n * sxy - sx * sy) / (n * sxx - sx * sx), n }' "$rows"
