#!/usr/bin/env bash
# The test command of the README: sets up what the tests need and runs the
# default suite (unit tests, validation at default resolution, bad input).
# Long validation runs are ignored tests: tests/run.sh --ignored runs them too.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v cargo >/dev/null || { echo "error: cargo not found: install Rust (rustup.rs)" >&2; exit 2; }
extra=()
if [ "${1:-}" = "--ignored" ]; then extra=(-- --include-ignored); fi
cargo fmt --all -- --check
cargo clippy --workspace --all-targets --release -- -D warnings
cargo test --workspace --release "${extra[@]}"
