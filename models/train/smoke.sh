#!/usr/bin/env bash
# The trainer's smoke run (under 2 minutes): a tiny dataset from lpnn-dataset, a few epochs,
# the ONNX export, onnxruntime against JAX (train.py fails above 1e-5), and the exported model
# loaded and run by the Rust scorer. Not in .ci/run: the trainer needs Python >= 3.12, which a
# fresh Debian 12 lacks (bash scripts/setup.sh --train sets it up where it exists).
set -euo pipefail
cd "$(dirname "$0")/../.."
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cargo build --release -q -p lpnn-dataset -p lpnn-cli
./target/release/lpnn-dataset generate --levels 12 --seed 5 --samples 32 --eps 64 --out "$tmp/data"
models/train/.venv/bin/python models/train/train.py --data "$tmp/data" --out "$tmp/smoke.onnx" \
  --epochs 3 --parity-dir "$tmp/parity"
./target/release/lpnn -q bake --scene ../shared/scenes/PCCMExample.glb --resolution 6 --samples 32 \
  --no-eval --model "$tmp/smoke.onnx" --out "$tmp/layout.json"
grep -q '"method": "lpnn"' "$tmp/layout.json"
echo "trainer smoke run: ok"
