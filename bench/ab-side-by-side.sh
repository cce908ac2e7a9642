#!/usr/bin/env bash
# A/B of two pelletdem binaries on one bench case, side by side: A pinned on core 0 and B on
# core 1 at the same time, then swapped, so that both see the same minute of a host whose speed
# changes within minutes (and differs between its cores). Compare the same core's figures.
#
# Usage: bench/ab-side-by-side.sh A B [CASE] [STEPS] [ROUNDS]
#   (defaults: drum-179, 100000 steps, 3 rounds; each run 1 thread)
# Prints per round: core 0 A, B | core 1 A, B | (A0 + A1) / (B0 + B1): > 1 means B is faster.
set -euo pipefail
A="$1"; B="$2"; CASE="${3:-drum-179}"; STEPS="${4:-100000}"; ROUNDS="${5:-3}"
command -v taskset >/dev/null || { echo "ab-side-by-side: taskset needed (util-linux)" >&2; exit 1; }
[ "$(nproc)" -ge 2 ] || { echo "ab-side-by-side: needs 2 cores" >&2; exit 1; }
tmp="$(mktemp -d)"; trap 'rm -rf "$tmp"' EXIT
run() {  # core binary -> seconds
  taskset -c "$1" "$2" bench "$CASE" --threads 1 --steps "$STEPS" --json | sed -n 's/.*"seconds": \([0-9.]*\).*/\1/p'
}
for _ in $(seq "$ROUNDS"); do
  run 0 "$A" > "$tmp/a0" & run 1 "$B" > "$tmp/b1"; wait
  run 0 "$B" > "$tmp/b0" & run 1 "$A" > "$tmp/a1"; wait
  a0=$(cat "$tmp/a0"); a1=$(cat "$tmp/a1"); b0=$(cat "$tmp/b0"); b1=$(cat "$tmp/b1")
  awk -v a0="$a0" -v a1="$a1" -v b0="$b0" -v b1="$b1" \
    'BEGIN { printf "core 0: A %.3f B %.3f | core 1: A %.3f B %.3f | A/B %.3f\n", a0, b0, a1, b1, (a0 + a1) / (b0 + b1) }'
done
