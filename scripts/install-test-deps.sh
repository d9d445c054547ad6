#!/usr/bin/env bash
# Installs what the test suite needs and this machine lacks. Safe to run repeatedly:
# Debian packages are installed only when missing.
set -euo pipefail

packages=()
need() { dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q 'install ok installed' || packages+=("$1"); }

# The browser tests drive Debian's Chromium through chromedriver.
need chromium
need chromium-driver
# The fleet tests start their own MQTT broker; mosquitto_pub/_sub are for the README's tour.
need mosquitto
need mosquitto-clients

if ((${#packages[@]})); then
  sudo_cmd=()
  [ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
  "${sudo_cmd[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq "${packages[@]}"
fi

command -v cargo-nextest >/dev/null || cargo install --locked cargo-nextest
