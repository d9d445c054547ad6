#!/bin/sh
# How long the README's first `cargo run --release -p waylinkd` takes on a fresh clone: a
# release build into an empty target directory (the crates already downloaded), then the
# daemon's start, until it answers /healthz. Prints the seconds of each, the build's CPU time
# (user and system, all cores), and the load average before and after (other builds on the
# machine slow it down: say so next to the number).
#
#   scripts/first-run.sh            # builds into a fresh temporary target directory
set -eu
cd "$(dirname "$0")/.."
target=$(mktemp -d)
data=$(mktemp -d)
trap 'kill "$daemon" 2>/dev/null || true; rm -rf "$target" "$data"' EXIT
port=18099
echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
start=$(date +%s)
CARGO_TARGET_DIR="$target" cargo build --release --offline -p waylinkd
built=$(date +%s)
times >"$target/build-times"
cpu=$(tail -n 1 "$target/build-times")
"$target/release/waylinkd" --listen "127.0.0.1:$port" --data-dir "$data" >/dev/null 2>&1 &
daemon=$!
until curl -sf "http://127.0.0.1:$port/healthz" >/dev/null; do
    if [ $(( $(date +%s) - built )) -gt 60 ]; then
        echo "waylinkd did not answer /healthz within 60 s" >&2
        exit 1
    fi
    sleep 0.1
done
ready=$(date +%s)
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "build: $((built - start)) s, start: $((ready - built)) s, first run: $((ready - start)) s"
echo "build CPU time (user, system): $cpu"
