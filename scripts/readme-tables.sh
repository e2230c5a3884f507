#!/usr/bin/env bash
# The only source of the README's compare table: runs `lpnn compare` with the settings the README
# states and puts its compare.md between the README's compare markers.
#   bash scripts/readme-tables.sh
set -euo pipefail
cd "$(dirname "$0")/.."
out=target/readme-compare
cargo run --release -q -p lpnn-cli -- -q compare --scene ../shared/scenes/cornell_box.glb \
  --resolution 10 --samples 128 --eps 256 --seed 0 --out-dir "$out"
python3 scripts/splice.py compare "$out/compare.md" README.md
cp "$out/error_vs_probes.png" docs/img/compare-cornell-error-vs-probes.png
echo "README compare table regenerated from $out/compare.md"
