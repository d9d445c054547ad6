#!/usr/bin/env bash
# Checks that the robot-side crates stay portable and that the ground station builds without
# the emulator:
# - waylink-protocol (without its default features) and waylink-firmware build as no_std
#   crates, and no crate in the firmware's dependency tree has its `std` or `alloc` feature on;
# - `waylinkd --no-default-features` holds no emulator code (no waylink-robot in its tree) and
#   refuses an `emulator:` address with a clear error;
# - the default `waylinkd` takes only the emulator's link host, not its tools (the simulator,
#   the tuner and the plots, with rayon, plotters and indicatif): a fresh clone's first build
#   stays short.
set -euo pipefail
cd "$(dirname "$0")/.."

cargo build -p waylink-protocol --no-default-features
cargo build -p waylink-firmware
features=$(cargo tree -p waylink-firmware -e features,normal --prefix none)
if grep -E 'feature "(std|alloc)"' <<<"$features"; then
  echo "check-portable: a std or alloc feature is on in waylink-firmware's dependencies" >&2
  exit 1
fi

if cargo tree -p waylinkd --no-default-features -e normal --prefix none | grep -q '^waylink-robot '; then
  echo "check-portable: waylinkd --no-default-features depends on waylink-robot" >&2
  exit 1
fi
if tools=$(cargo tree -p waylinkd -e normal --prefix none | grep -E '^(rayon|plotters|indicatif) '); then
  echo "check-portable: the default waylinkd builds the emulator's tools: $tools" >&2
  exit 1
fi
cargo build -p waylinkd --no-default-features --bin waylinkd
answer=$(target/debug/waylinkd --check-config --robot r1=emulator: 2>&1 || true)
if ! grep -q 'built without the emulator' <<<"$answer"; then
  echo "check-portable: an emulator: address was not refused clearly: $answer" >&2
  exit 1
fi
echo "check-portable: ok"
