#!/usr/bin/env bash
# Builds the board images of boards/ (thumbv7em-none-eabihf, release), checks their format
# and lints, prints each image's flash and RAM use, and fails if one does not fit its chip:
# the STM32F405 and STM32F407 have 1 MB of flash and 128 KB of SRAM1+SRAM2, where the
# images keep their statics and stack (the 64 KB CCM is left unused). Needs the target and
# binutils-arm-none-eabi (scripts/install-test-deps.sh installs both).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root/boards"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}/boards"

flash_limit=$((1024 * 1024))
ram_limit=$((128 * 1024))

cargo fmt --all --check
status=0
for board in qemu-stm32f405 epuck2; do
  cargo clippy --release --quiet -p "$board" -- -D warnings
  cargo build --release --quiet -p "$board"
  image="$CARGO_TARGET_DIR/thumbv7em-none-eabihf/release/$board"
  # Flash holds the vector table, code, constants and the initial values of .data; RAM holds
  # .data, .bss and .uninit, and the stack takes the rest.
  read -r flash ram < <(arm-none-eabi-size -A "$image" | awk '
    $1 == ".vector_table" || $1 == ".text" || $1 == ".rodata" { flash += $2 }
    $1 == ".data" { flash += $2; ram += $2 }
    $1 == ".bss" || $1 == ".uninit" { ram += $2 }
    END { print flash + 0, ram + 0 }')
  awk -v board="$board" -v flash="$flash" -v ram="$ram" -v fl="$flash_limit" -v rl="$ram_limit" 'BEGIN {
    printf "%-16s flash %7d of %7d bytes (%4.1f %%), RAM %6d of %6d bytes (%4.1f %%), %6d bytes left for the stack\n",
      board, flash, fl, 100 * flash / fl, ram, rl, 100 * ram / rl, rl - ram }'
  if ((flash > flash_limit || ram > ram_limit)); then
    echo "build-boards.sh: $board does not fit its chip" >&2
    status=1
  fi
done
exit "$status"
