#!/usr/bin/env bash
# Sets up the machine and runs everything CI checks: formatting, clippy, the whole test suite,
# the API docs.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo fmt --all -- --check
cargo clippy --workspace --all-targets -- -D warnings
cargo test --workspace --all-targets
cargo test --workspace --doc
# The API docs build without a broken link.
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps
