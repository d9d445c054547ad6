#!/usr/bin/env bash
# Runs every test of the workspace (unit, integration, doc tests).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo nextest run --workspace --release --no-fail-fast
cargo test --workspace --release --doc
