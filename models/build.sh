#!/usr/bin/env bash
# Rebuilds the shipped scorer end to end and its model card's quality table:
#   1. the dataset: 500 generated levels labelled by the greedy teacher (about 11 min on 2 cores)
#   2. the model: models/lpnn.onnx, models/lpnn.train.json, models/train/curves.csv and the
#      parity files models/parity/*.npy (about 2 min)
#   3. the quality table: models/quality.md and models/quality.json (about 10 min)
# Usage: bash models/build.sh [DATA_DIR]   (default: target/lpnn-data; reused when present)
# Needs the trainer's environment: bash scripts/setup.sh --train
set -euo pipefail
cd "$(dirname "$0")/.."
data=${1:-target/lpnn-data}
cargo build --release -p lpnn-dataset
if [ ! -f "$data/manifest.json" ]; then
  ./target/release/lpnn-dataset generate --levels 500 --seed 1 --out "$data"
fi
cp "$data/manifest.json" models/dataset/manifest.json
models/train/.venv/bin/python models/train/train.py --data "$data" --out models/lpnn.onnx \
  --epochs 30 --curves models/train/curves.csv --parity-dir models/parity
# The binaries embed the model: rebuild them before measuring.
cargo build --release -p lpnn-dataset
./target/release/lpnn-dataset quality --data "$data" --scenes ../shared/scenes --teacher-spread --out models/quality.md
# The summary goes into the model card and the README, the only places it is shown.
python3 scripts/splice.py quality models/quality_summary.md models/README.md
python3 scripts/splice.py quality models/quality_summary.md README.md
