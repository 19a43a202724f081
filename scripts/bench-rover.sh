#!/usr/bin/env bash
# Resource use of one rover's swarmrank-bridge + swarmrank-agent on this machine.
#
# Starts an emulated rover (`swarmrank-bridge emulate`: mock rosbridge at 10 Hz poses, fake
# XBee at RATE_HZ beacon packets with DB queries), then `swarmrank-bridge run` on it (which
# spawns its agent), lets it settle for WARMUP_S, and samples both processes over SAMPLE_S:
# CPU from /proc/<pid>/stat (utime + stime, in % of one core over the window) and RSS from
# /proc/<pid>/status (VmRSS at the end, VmHWM peak). The emulator's own CPU is not counted
# (it stands in for the radio and ROS). Targets (docs/hardware.md): RSS <= 30 MB together,
# CPU <= 5 % of one core.
#
# Usage: scripts/bench-rover.sh [BIN_DIR]   (default target/release; build first with
#   cargo build --release -p swarmrank-hardware --bins && cargo build --release -p swarmrank-protocol --bins)
# Environment: RATE_HZ (20), WARMUP_S (5), SAMPLE_S (20), SPEED (0.4 m/s).
set -euo pipefail

BIN_DIR=${1:-target/release}
RATE_HZ=${RATE_HZ:-20}
WARMUP_S=${WARMUP_S:-5}
SAMPLE_S=${SAMPLE_S:-20}
SPEED=${SPEED:-0.4}
BRIDGE="$BIN_DIR/swarmrank-bridge"
for b in "$BRIDGE" "$BIN_DIR/swarmrank-agent"; do
  [[ -x "$b" ]] || { echo "missing $b (build it first)" >&2; exit 1; }
done
BRIDGE=$(realpath "$BRIDGE")

WORK=$(mktemp -d)
EMU_PID=""
RUN_PID=""
cleanup() {
  [[ -n "$RUN_PID" ]] && kill -TERM "$RUN_PID" 2>/dev/null && wait "$RUN_PID" 2>/dev/null || true
  [[ -n "$EMU_PID" ]] && kill -TERM "$EMU_PID" 2>/dev/null && wait "$EMU_PID" 2>/dev/null || true
  rm -f /dev/shm/sr_emulated_r0_* 2>/dev/null || true
  rm -rf "$WORK"
}
trap cleanup EXIT

cd "$WORK"
"$BRIDGE" emulate --config-out bridge.toml --rate-hz "$RATE_HZ" --speed-mps "$SPEED" \
  --trial-dir trials --state-dir state 2>emulate.log &
EMU_PID=$!
for _ in $(seq 100); do [[ -s bridge.toml ]] && break; sleep 0.05; done
[[ -s bridge.toml ]] || { cat emulate.log >&2; exit 1; }

"$BRIDGE" run --config bridge.toml >run.out 2>run.log &
RUN_PID=$!
sleep "$WARMUP_S"
AGENT_PID=$(pgrep -P "$RUN_PID" swarmrank-agent | head -n1 || true)
[[ -n "$AGENT_PID" ]] || { echo "no agent child"; cat run.log >&2; exit 1; }

TCK=$(getconf CLK_TCK)
ticks() { awk '{ print $14 + $15 }' "/proc/$1/stat"; }   # utime + stime
kib() { awk -v k="$2" '$1 == k":" { print $2 }' "/proc/$1/status"; }
b0=$(ticks "$RUN_PID"); a0=$(ticks "$AGENT_PID"); t0=$(date +%s.%N)
sleep "$SAMPLE_S"
b1=$(ticks "$RUN_PID"); a1=$(ticks "$AGENT_PID"); t1=$(date +%s.%N)
brss=$(kib "$RUN_PID" VmRSS); arss=$(kib "$AGENT_PID" VmRSS)
bhwm=$(kib "$RUN_PID" VmHWM); ahwm=$(kib "$AGENT_PID" VmHWM)
bthr=$(awk '$1 == "Threads:" { print $2 }' "/proc/$RUN_PID/status")

awk -v b0="$b0" -v b1="$b1" -v a0="$a0" -v a1="$a1" -v t0="$t0" -v t1="$t1" -v tck="$TCK" \
    -v brss="$brss" -v arss="$arss" -v bhwm="$bhwm" -v ahwm="$ahwm" -v rate="$RATE_HZ" \
    -v bthr="$bthr" 'BEGIN {
  w = t1 - t0
  bc = 100 * (b1 - b0) / tck / w; ac = 100 * (a1 - a0) / tck / w
  printf "window %.1f s, beacon %s Hz, poses 10 Hz\n", w, rate
  printf "bridge: CPU %.2f %% of a core, RSS %.1f MB (peak %.1f), %d threads\n", bc, brss/1024, bhwm/1024, bthr
  printf "agent:  CPU %.2f %% of a core, RSS %.1f MB (peak %.1f)\n", ac, arss/1024, ahwm/1024
  printf "total:  CPU %.2f %% of a core (target <= 5), RSS %.1f MB (target <= 30)\n", bc + ac, (brss + arss)/1024
}'
kill -TERM "$RUN_PID"; wait "$RUN_PID" || true; RUN_PID=""
echo "bridge summary: $(cat run.out)"
