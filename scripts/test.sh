#!/usr/bin/env bash
# Runs every test of the workspace (unit, integration, doc tests), with every cargo feature
# (the optional Foxglove live server included).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo nextest run --workspace --release --all-features --no-fail-fast
cargo test --workspace --release --all-features --doc
