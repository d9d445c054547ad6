#!/usr/bin/env bash
# Runs every test of the workspace (unit, integration, doc tests), with every cargo feature
# (the optional Foxglove live server included): with cargo-nextest where it is installed
# (scripts/install-test-deps.sh installs it), else with plain `cargo test`; then the unit tests
# of the browser app's pure modules (tests/web) with Node's built-in test runner.
set -euo pipefail
cd "$(dirname "$0")/.."
if cargo nextest --version >/dev/null 2>&1; then
  cargo nextest run --workspace --release --all-features --no-fail-fast
  cargo test --workspace --release --all-features --doc
else
  echo "test.sh: cargo-nextest is not installed, running the tests with cargo test instead" \
    "(scripts/install-test-deps.sh installs it)" >&2
  # cargo test runs the doc tests too.
  cargo test --workspace --release --all-features --no-fail-fast
fi
if command -v node >/dev/null; then
  node --test tests/web/*.test.mjs
elif [ "${CI:-}" = "true" ]; then
  echo "test.sh: node is missing (scripts/install-test-deps.sh installs it): the browser app's unit tests cannot run" >&2
  exit 1
else
  echo "" >&2
  echo "!!!!!!!!!! test.sh: node is missing (run scripts/install-test-deps.sh): the browser app's unit tests NOT RUN !!!!!!!!!!" >&2
  echo "" >&2
fi
