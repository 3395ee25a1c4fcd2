#!/usr/bin/env bash
# What CI runs (.ci/run calls this): install what the tests need, then format, lint and test.
# Idempotent; run it locally before pushing.
set -euo pipefail
cd "$(dirname "$0")/.."

# Tests that need an outside tool fail instead of skipping when it is missing.
export KELVIN_REQUIRE_TOOLS=1
export CARGO_TERM_COLOR=never

# The Khronos glTF-Validator (npm) checks every glTF export in the end-to-end tests.
if [ ! -d tests/validator/node_modules/gltf-validator ]; then
  command -v npm >/dev/null || { apt-get update -qq && apt-get install -y -qq nodejs npm; }
  npm ci --prefix tests/validator --no-audit --no-fund
fi

# The window tests and image snapshots render through wgpu on lavapipe (Vulkan on the CPU).
if ! ls /usr/share/vulkan/icd.d/lvp_icd.*.json >/dev/null 2>&1; then
  apt-get update -qq && apt-get install -y -qq mesa-vulkan-drivers
fi

# The build writes a few GB to target/; say how much room there was, so that a
# "No space left on device" in the log is recognisable as the disk, not the code.
df -h . | sed 's/^/disk: /'

cargo fmt --all --check
cargo clippy --workspace --all-targets --locked -- -D warnings
cargo test --workspace --locked
