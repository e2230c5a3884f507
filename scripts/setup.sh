#!/usr/bin/env bash
# Everything a fresh Debian 12 machine needs to build and test lpnn. Idempotent: run it again at
# any time. Needs root (or sudo) for apt.
set -euo pipefail
cd "$(dirname "$0")/.."

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

# System packages: a C/C++ compiler for meshoptimizer, Vulkan (lavapipe) for the GPU backend,
# a font for the text of PNG plots.
need=()
for pkg in build-essential pkg-config mesa-vulkan-drivers libvulkan1 ca-certificates curl fonts-dejavu-core; do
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
echo "setup: ok ($(rustc -V))"
