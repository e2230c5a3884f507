#!/usr/bin/env bash
# Layout files at scale (#23, large outputs): benches/src/bin/layout_files.rs writes and reads
# layouts of 10k, 100k and 1M probes as JSON and as binary glTF and prints their sizes and
# times; this writes the table into docs/layout-files.md below its marker line.
#
#   scripts/layout_files.sh [--rounds R] [--sizes N,N,...]
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked -q -p lpnn-benches --bin layout_files
start=$(date +%s)
table=$(target/release/layout_files "$@")
secs=$(($(date +%s) - start))
out=docs/layout-files.md
marker='<!-- Below: written by scripts/layout_files.sh. -->'
{
    awk -v m="$marker" '{ print } $0 == m { exit }' "$out"
    echo
    echo "\`scripts/layout_files.sh $*\` ($(date -u +%F), $(nproc) cores, ${secs} s in all):"
    echo
    echo "$table"
} >"$out.tmp"
mv "$out.tmp" "$out"
cat "$out"
