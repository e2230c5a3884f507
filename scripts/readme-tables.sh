#!/usr/bin/env bash
# The only source of the README's compare table: runs `lpnn compare` with the settings the README
# states and puts its compare.md between the README's compare markers.
#   bash scripts/readme-tables.sh
set -euo pipefail
cd "$(dirname "$0")/.."
out=target/readme-compare
cargo run --release -q -p lpnn-cli -- -q compare --scene ../shared/scenes/cornell_box.glb \
  --resolution 10 --samples 128 --eps 256 --seed 0 --out-dir "$out"
python3 - "$out/compare.md" README.md <<'PY'
import sys
table, readme = sys.argv[1], sys.argv[2]
begin, end = "<!-- compare:begin (scripts/readme-tables.sh) -->", "<!-- compare:end -->"
text = open(readme).read()
if begin not in text or end not in text:
    sys.exit(f"{readme}: no compare markers")
head, rest = text.split(begin, 1)
_, tail = rest.split(end, 1)
open(readme, "w").write(head + begin + "\n" + open(table).read() + end + tail)
PY
cp "$out/error_vs_probes.png" docs/img/compare-cornell-error-vs-probes.png
echo "README compare table regenerated from $out/compare.md"
