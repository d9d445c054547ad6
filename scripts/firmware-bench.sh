#!/usr/bin/env bash
# Measures the firmware on an emulated STM32F405 (docs/BENCHMARKS.md, "Firmware on the
# target"): boots the qemu-stm32f405 image with its measurements (scripts/qemu-robot.sh
# --measure) under `-icount shift=0`, where every instruction takes 1 ns of virtual time and
# TIM2, clocked at 1 GHz of it, counts instructions; puts waylinkd in front of it, drives the
# paper's rectangle, and prints the report the image writes on USART1 when the run ends:
# instructions per tick by kind, per 5 ms control period and per main-loop pass, the clock's
# count per tick (1 000 000 when it counts instructions), and the stack's high-water mark.
# Then the image's flash and RAM (scripts/build-boards.sh prints the default images').
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
work="$(mktemp -d)"
pids=()
cleanup() {
  for pid in "${pids[@]}"; do kill "$pid" 2>/dev/null || true; done
  rm -rf "$work"
}
trap cleanup EXIT

# The same selection as scripts/test.sh builds, so that this is a no-op after the tests;
# WAYLINKD names another waylinkd binary to use instead.
waylinkd="${WAYLINKD:-}"
if [ -z "$waylinkd" ]; then
  cargo build --release --quiet --workspace --tests --all-features
  waylinkd="${CARGO_TARGET_DIR:-target}/release/waylinkd"
fi
scripts/qemu-robot.sh --measure -icount shift=0 --report "$work/report" >"$work/qemu.out" 2>"$work/qemu.err" &
pids+=($!)
until grep -q '^pty: ' "$work/qemu.out" 2>/dev/null; do sleep 0.2; done
pty="$(sed -n 's/^pty: //p' "$work/qemu.out")"
port=18$((RANDOM % 900 + 100))
api="http://127.0.0.1:$port/api/robots/q"
"$waylinkd" --listen "127.0.0.1:$port" --data-dir "$work/data" \
  --robot "q=serial:$pty:115200" 2>"$work/waylinkd.log" &
pids+=($!)
until curl -sf "$api" | grep -q '"link":"connected"'; do sleep 0.2; done
curl -sf -X PUT -H 'content-type: application/json' "$api/mission" \
  -d '{"waypoints":[{"x":200,"y":200},{"x":600,"y":200},{"x":600,"y":500},{"x":200,"y":500},{"x":200,"y":200}]}' >/dev/null
until curl -sf "$api" | grep -q '"state":"ready"'; do sleep 0.2; done
curl -sf -X POST "$api/start" >/dev/null
until grep -q 'measure stack' "$work/report" 2>/dev/null; do sleep 0.5; done
cat "$work/report"
image="${CARGO_TARGET_DIR:-target}/boards/thumbv7em-none-eabihf/release/qemu-stm32f405"
arm-none-eabi-size -A "$image" | grep -E '^\.(vector_table|text|rodata|data|bss|uninit) '
