#!/usr/bin/env bash
# Cost of watching a run (issue 13): lockstep `launch` and in-process `run` with and without
# `--mcap`, and `launch --view` at full speed with no page open; the MCAP bytes per
# robot-step. Runs alternate (plain, mcap, view) so the three see the same machine load; the
# median of REPEATS pairs is reported. Also checks that runs.csv is the same with and without.
# Launch is timed twice: run.json's steps/s (from the start of stepping to the last step) and
# the whole command's wall time, which also pays for the recording's writer draining its queue
# after the last step. The load average before and after goes in the output.
#
#   scripts/bench-record.sh            # 10 000 steps, 5 repeats (about 2 minutes)
#   QUICK=1 scripts/bench-record.sh    # 3 000 steps, 3 repeats
#   BIN=target/release/swarmrank-launcher SKIP_BUILD=1 scripts/bench-record.sh
#                                      # the test build's copy of the CLI, no cargo build
#
# Prints a markdown section for BENCHMARKS.md on stdout; details go to stderr.
set -euo pipefail
cd "$(dirname "$0")/.."

QUICK=${QUICK:-0}
if [[ $QUICK == 1 ]]; then STEPS=3000; REPEATS=3; else STEPS=10000; REPEATS=5; fi
[[ ${SKIP_BUILD:-0} == 1 ]] || cargo build --release --workspace --bins >&2
BIN=${BIN:-target/release/swarmrank}
load_before=$(cut -d' ' -f1-3 /proc/loadavg)
OUT=$(mktemp -d /tmp/bench-record.XXXXXX)
trap 'rm -rf "$OUT"' EXIT
common=(--steps "$STEPS" --no-stop-at-consensus --no-picture)
port=$((20000 + RANDOM % 20000))

launch_sps() { python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['launch']['steps_per_s'])" "$1/run.json"; }
timed() { local s e; s=$(date +%s.%N); "$@" >/dev/null 2>&1; e=$(date +%s.%N); python3 -c "print($STEPS/($e-$s))"; }
# A launch: its run.json steps/s to $2, the whole command's steps per wall second to $3.
launch() {
  local out=$1 sps=$2 wall=$3 s e; shift 3
  s=$(date +%s.%N); "$BIN" launch --lockstep --out "$out" "${common[@]}" "$@" >/dev/null 2>&1; e=$(date +%s.%N)
  launch_sps "$out" >>"$sps"; python3 -c "print($STEPS/($e-$s))" >>"$wall"
}

for i in $(seq "$REPEATS"); do
  echo "== repeat $i" >&2
  launch "$OUT/plain" "$OUT/launch-plain.txt" "$OUT/wall-plain.txt"
  launch "$OUT/mcap" "$OUT/launch-mcap.txt" "$OUT/wall-mcap.txt" --mcap "$OUT/launch.mcap"
  cmp -s "$OUT/plain/runs.csv" "$OUT/mcap/runs.csv" || { echo "runs.csv differs with --mcap" >&2; exit 1; }
  launch "$OUT/view" "$OUT/launch-view.txt" "$OUT/wall-view.txt" --view --view-port "$port" --view-speed max --view-hold 0
  cmp -s "$OUT/plain/runs.csv" "$OUT/view/runs.csv" || { echo "runs.csv differs with --view" >&2; exit 1; }
  timed "$BIN" run --out "$OUT/rplain" "${common[@]}" >>"$OUT/run-plain.txt"
  timed "$BIN" run --out "$OUT/rmcap" --mcap "$OUT/run.mcap" "${common[@]}" >>"$OUT/run-mcap.txt"
done

median() { sort -g "$1" | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
lp=$(median "$OUT/launch-plain.txt"); lm=$(median "$OUT/launch-mcap.txt"); lv=$(median "$OUT/launch-view.txt")
rp=$(median "$OUT/run-plain.txt"); rm_=$(median "$OUT/run-mcap.txt")
wp=$(median "$OUT/wall-plain.txt"); wm=$(median "$OUT/wall-mcap.txt"); wv=$(median "$OUT/wall-view.txt")
load_after=$(cut -d' ' -f1-3 /proc/loadavg)
echo "launch steps/s plain: $(tr '\n' ' ' <"$OUT/launch-plain.txt")" >&2
echo "launch steps/s mcap:  $(tr '\n' ' ' <"$OUT/launch-mcap.txt")" >&2
echo "launch wall plain:    $(tr '\n' ' ' <"$OUT/wall-plain.txt")" >&2
echo "launch wall mcap:     $(tr '\n' ' ' <"$OUT/wall-mcap.txt")" >&2
bytes=$(stat -c %s "$OUT/launch.mcap")
robots=$(python3 -c "import json; print(json.load(open('$OUT/plain/run.json'))['config']['agents'])")
python3 - "$lp" "$lm" "$lv" "$rp" "$rm_" "$bytes" "$wp" "$wm" "$wv" "$robots" "$STEPS" "$REPEATS" "$load_before" "$load_after" <<'PY'
import sys
lp, lm, lv, rp, rm, b, wp, wm, wv = map(float, sys.argv[1:10]); robots, steps, reps = map(int, sys.argv[10:13])
load_before, load_after = sys.argv[13:15]
print(f"### Recording and the live view (`scripts/bench-record.sh`, {steps} steps, median of {reps})\n")
print("| runtime | plain steps/s | with `--mcap` | slower | `--view` (no page) | slower |")
print("|---|---:|---:|---:|---:|---:|")
print(f"| `launch --lockstep` (run.json) | {lp:.0f} | {lm:.0f} | {100*(1-lm/lp):.0f} % | {lv:.0f} | {100*(1-lv/lp):.0f} % |")
print(f"| `launch --lockstep` (whole command, wall) | {wp:.0f} | {wm:.0f} | {100*(1-wm/wp):.0f} % | {wv:.0f} | {100*(1-wv/wp):.0f} % |")
print(f"| `run` (in-process) | {rp:.0f} | {rm:.0f} | {100*(1-rm/rp):.0f} % | – | – |")
print(f"\nMCAP: {b/1e6:.1f} MB for {steps} steps × {robots} robots = {b/(steps*robots):.0f} bytes per robot-step "
      "(LZ4 chunks, robots' own estimates every 10 steps).")
print(f"\nLoad average (1, 5, 15 min) before: {load_before}; after: {load_after}.")
PY
