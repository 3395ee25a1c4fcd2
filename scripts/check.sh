#!/usr/bin/env bash
# What CI runs (.ci/run calls this): install what the tests need, then format, lint and test.
# Idempotent; run it locally before pushing.
set -euo pipefail
cd "$(dirname "$0")/.."

# Tests that need an outside tool fail instead of skipping when it is missing.
export KELVIN_REQUIRE_TOOLS=1
export CARGO_TERM_COLOR=never

# Nothing outside Rust is needed yet; later tools (apt/npm) are installed here, idempotently.

cargo fmt --all --check
cargo clippy --workspace --all-targets --locked -- -D warnings
cargo test --workspace --locked
