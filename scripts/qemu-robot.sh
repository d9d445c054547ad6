#!/usr/bin/env bash
# Boots the Waylink firmware on an emulated STM32F4: builds the qemu-stm32f405 image
# (boards/) if needed, starts `qemu-system-arm -machine netduinoplus2` with the robot's link,
# USART3, on a pseudo-terminal, and prints `pty: /dev/pts/N` as its first line, as
# `robot-emulator serve --pty` does. Then: waylinkd --robot q=serial:/dev/pts/N:115200
#
# Options:
#   -icount ARG      QEMU's instruction counting (e.g. shift=0: 1 ns of virtual time per
#                    instruction), for deterministic time and the measurements
#   --monitor PATH   QEMU's monitor on a Unix socket at PATH (e.g. for system_reset)
#   --measure        the image with the on-target measurements (docs/BENCHMARKS.md)
#   --report FILE    where USART1 (the measurement report) goes; discarded without it
# QEMU runs in the foreground; stop it with Ctrl-C or by killing this script's process.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"

features=()
qemu_options=()
monitor=(-monitor none)
report=null
while (($#)); do
  case "$1" in
    -icount | --icount) qemu_options+=(-icount "$2"); shift ;;
    --monitor) monitor=(-monitor "unix:$2,server=on,wait=off"); shift ;;
    --measure) features=(--features measure) ;;
    --report) report="file:$2"; shift ;;
    *) echo "qemu-robot.sh: unknown option $1 (see the comment at the top of the script)" >&2; exit 2 ;;
  esac
  shift
done
command -v qemu-system-arm >/dev/null ||
  { echo "qemu-robot.sh: qemu-system-arm is missing (scripts/install-test-deps.sh installs it)" >&2; exit 1; }

# The board workspace builds for thumbv7em-none-eabihf into its own folder of the target tree.
target_dir="${CARGO_TARGET_DIR:-$root/target}/boards"
(cd "$root/boards" && CARGO_TARGET_DIR="$target_dir" cargo build --release --quiet -p qemu-stm32f405 "${features[@]}") >&2
image="$target_dir/thumbv7em-none-eabihf/release/qemu-stm32f405"

# QEMU names the pseudo-terminal on stdout ("char device redirected to /dev/pts/N (label
# serial2)"): that line becomes `pty: PATH`, anything else QEMU prints goes to stderr.
exec qemu-system-arm -machine netduinoplus2 -display none "${monitor[@]}" "${qemu_options[@]}" \
  -serial "$report" -serial null -serial pty -kernel "$image" \
  > >(while IFS= read -r line; do
    if [[ "$line" =~ redirected\ to\ (/dev/pts/[0-9]+) ]]; then
      echo "pty: ${BASH_REMATCH[1]}"
    else
      echo "$line" >&2
    fi
  done)
