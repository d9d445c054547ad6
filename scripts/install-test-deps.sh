#!/usr/bin/env bash
# Installs what the test suite needs and this machine lacks. Safe to run repeatedly:
# Debian packages are installed only when missing, axe-core only when its folder lacks it.
set -euo pipefail
cd "$(dirname "$0")/.."

packages=()
need() { dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q 'install ok installed' || packages+=("$1"); }

# The browser tests drive Debian's Chromium through chromedriver.
need chromium
need chromium-driver
# The fleet tests start their own MQTT broker; mosquitto_pub/_sub are for the README's tour.
need mosquitto
need mosquitto-clients
# The TLS broker test makes its certificates with openssl.
need openssl
# Node runs the browser app's unit tests (tests/web); npm installs axe-core.
command -v node >/dev/null || need nodejs
command -v npm >/dev/null || need npm
# The board images (scripts/build-boards.sh): their sizes, and QEMU for the hardware-in-the-
# loop test (tests/tests/qemu.rs, scripts/qemu-robot.sh).
need binutils-arm-none-eabi
need qemu-system-arm

if ((${#packages[@]})); then
  sudo_cmd=()
  [ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
  "${sudo_cmd[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq "${packages[@]}"
fi

# The accessibility audit of the browser tests injects axe-core (major version 4) into the
# page; the third-party master test (tests/tests/vda5050_lib.rs) runs vda-5050-lib's
# MasterController. They go into target/ (ignored by git), with no package.json or lock file
# written. They are installed together: an install with --no-save may remove what an earlier one
# left.
deps=target/test-deps
if [ ! -f "$deps/node_modules/axe-core/axe.min.js" ] ||
  [ ! -f "$deps/node_modules/vda-5050-lib/package.json" ]; then
  mkdir -p "$deps"
  npm install --no-save --no-package-lock --no-audit --no-fund --prefix "$deps" axe-core@4 vda-5050-lib@1.4.0
fi

command -v cargo-nextest >/dev/null || cargo install --locked cargo-nextest
# The board images' target: the core library for the Cortex-M4F.
rustup target list --installed | grep -qx thumbv7em-none-eabihf || rustup target add thumbv7em-none-eabihf
