#!/usr/bin/env bash
# One short run on a machine with a GPU: build, run the GPU tests (an adapter is required),
# run the GPU benches beside the CPU, and print one table. About 5 minutes after the build.
#   bash scripts/gpu-check.sh            (after bash scripts/setup.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
export LPNN_REQUIRE_GPU=1
command -v vulkaninfo >/dev/null && vulkaninfo --summary 2>/dev/null | grep -E "deviceName|driverName|apiVersion" || true
cargo build --release --locked -p lpnn-cli
cargo test --release --locked -p lpnn-tests --test gpu -- --nocapture 2>&1 | tee /tmp/lpnn-gpu-tests.log | grep -E "^test |on |GPU-CPU|probes|hits|candidates"
out=$(cargo bench --locked -p lpnn-benches --bench gpu -- --noplot --warm-up-time 1 --measurement-time 5 2>&1 | tee /tmp/lpnn-gpu-bench.log)
echo
echo "| benchmark | time (median) | throughput (median) |"
echo "|---|---|---|"
echo "$out" | awk '
  /^gpu\// { name=$1 }
  /time:/ { for (i = 1; i <= NF; i++) if ($i == "time:") t = $(i+3) " " $(i+4) }
  /thrpt:/ { for (i = 1; i <= NF; i++) if ($i == "thrpt:") printf "| %s | %s | %s %s |\n", name, t, $(i+3), $(i+4) }'
grep -h "^GPU:" /tmp/lpnn-gpu-bench.log | head -1
