#!/usr/bin/env bash
# Everything a fresh Debian 12 machine needs to build and test lpnn. Idempotent: run it again at
# any time. Needs root (or sudo) for apt.
#
#   bash scripts/setup.sh           build, test and run: toolchain, crates, onnxruntime's library
#   bash scripts/setup.sh --train   also the Python environment of the trainer (models/train)
set -euo pipefail
cd "$(dirname "$0")/.."

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

# System packages: a C/C++ compiler for meshoptimizer, Vulkan (lavapipe) for the GPU backend,
# a font for the text of PNG plots, Slurm and munge for the test of tiled bakes on a one-node
# cluster (scripts/slurm_tiles_test.sh starts its own daemons; none is configured here).
need=()
# python3-pip fetches onnxruntime's wheel (the scorer's shared library comes from it).
for pkg in build-essential pkg-config mesa-vulkan-drivers libvulkan1 ca-certificates curl fonts-dejavu-core python3 python3-pip slurm-wlm munge; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || need+=("$pkg")
done
if [ ${#need[@]} -gt 0 ]; then
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}"
fi

# Rust 1.95 or newer (edition 2024). Debian's own rustc is too old; use rustup where missing.
if ! command -v cargo >/dev/null 2>&1; then
  if [ -x "$HOME/.cargo/bin/cargo" ]; then
    export PATH="$HOME/.cargo/bin:$PATH"
  else
    curl -sSf https://sh.rustup.rs | sh -s -- -y --profile minimal --default-toolchain 1.95.0
    export PATH="$HOME/.cargo/bin:$PATH"
  fi
fi
if ! rustc -V | awk '{split($2, v, "."); exit !(v[1] > 1 || (v[1] == 1 && v[2] >= 95))}'; then
  if command -v rustup >/dev/null 2>&1; then
    rustup toolchain install 1.95.0 --profile minimal
    rustup default 1.95.0
  else
    echo "setup: rustc $(rustc -V) is older than 1.95 and rustup is not installed" >&2
    exit 1
  fi
fi
command -v rustfmt >/dev/null 2>&1 || { command -v rustup >/dev/null && rustup component add rustfmt clippy; } || true

# Crates, so the build itself needs no network.
cargo fetch --locked 2>/dev/null || cargo fetch

# onnxruntime's shared library for the LPNN scorer (ort loads it at run time; its own download
# reaches a host we cannot). Taken from the PyPI wheel into .tools/onnxruntime, where the
# scorer looks by default; ORT_DYLIB_PATH overrides it.
ORT_VERSION=1.31.1
ORT_DIR=.tools/onnxruntime
if [ ! -f "$ORT_DIR/libonnxruntime.so.$ORT_VERSION" ]; then
  tmp=$(mktemp -d)
  python3 -m pip download -q --no-deps --only-binary=:all: --dest "$tmp" \
    --platform manylinux_2_27_x86_64 --platform manylinux_2_28_x86_64 --python-version 3.11 \
    "onnxruntime==$ORT_VERSION"
  mkdir -p "$ORT_DIR"
  python3 - "$tmp"/onnxruntime-*.whl "$ORT_DIR" "$ORT_VERSION" <<'PY'
import sys, zipfile, os
wheel, out, version = sys.argv[1:4]
name = f"onnxruntime/capi/libonnxruntime.so.{version}"
with zipfile.ZipFile(wheel) as z, open(os.path.join(out, os.path.basename(name)), "wb") as f:
    f.write(z.read(name))
PY
  ln -sf "libonnxruntime.so.$ORT_VERSION" "$ORT_DIR/libonnxruntime.so"
  rm -rf "$tmp"
fi

# The Khronos glTF Validator, which the tests run on every glTF lpnn writes (--gltf-out and
# .glb layouts): Node.js from Debian where there is none, the validator from npm into .tools.
if ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; then
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq nodejs npm
fi
VALIDATOR_VERSION=2.0.0-dev.3.10
VALIDATOR_DIR=.tools/gltf-validator
if ! grep -qs "\"version\": \"$VALIDATOR_VERSION\"" "$VALIDATOR_DIR/node_modules/gltf-validator/package.json"; then
  mkdir -p "$VALIDATOR_DIR"
  npm install -q --no-audit --no-fund --save-exact --prefix "$VALIDATOR_DIR" "gltf-validator@$VALIDATOR_VERSION"
fi

# The trainer's Python environment, only when asked (the main job needs no Python).
if [ "${1:-}" = "--train" ]; then
  bash models/train/setup.sh
fi
echo "setup: ok ($(rustc -V), onnxruntime $ORT_VERSION in $ORT_DIR, glTF Validator $VALIDATOR_VERSION in $VALIDATOR_DIR)"
