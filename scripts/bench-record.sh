#!/usr/bin/env bash
# Cost of watching a run (issue 13): lockstep `launch` and in-process `run` with and without
# `--mcap` (LZ4 chunks, the default, and `--mcap-compression none`), and `launch --view` at
# full speed with no page open; the MCAP bytes per robot-step of both. Runs alternate (plain,
# mcap, mcap none, view) so they all see the same machine load; the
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
  launch "$OUT/mcapn" "$OUT/launch-mcapn.txt" "$OUT/wall-mcapn.txt" --mcap "$OUT/launch-none.mcap" --mcap-compression none
  cmp -s "$OUT/plain/runs.csv" "$OUT/mcapn/runs.csv" || { echo "runs.csv differs with --mcap-compression none" >&2; exit 1; }
  launch "$OUT/view" "$OUT/launch-view.txt" "$OUT/wall-view.txt" --view --view-port "$port" --view-speed max --view-hold 0
  cmp -s "$OUT/plain/runs.csv" "$OUT/view/runs.csv" || { echo "runs.csv differs with --view" >&2; exit 1; }
  timed "$BIN" run --out "$OUT/rplain" "${common[@]}" >>"$OUT/run-plain.txt"
  timed "$BIN" run --out "$OUT/rmcap" --mcap "$OUT/run.mcap" "${common[@]}" >>"$OUT/run-mcap.txt"
  timed "$BIN" run --out "$OUT/rmcapn" --mcap "$OUT/run-none.mcap" --mcap-compression none "${common[@]}" >>"$OUT/run-mcapn.txt"
done

median() { sort -g "$1" | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
lp=$(median "$OUT/launch-plain.txt"); lm=$(median "$OUT/launch-mcap.txt"); lv=$(median "$OUT/launch-view.txt")
rp=$(median "$OUT/run-plain.txt"); rm_=$(median "$OUT/run-mcap.txt"); rn=$(median "$OUT/run-mcapn.txt")
wp=$(median "$OUT/wall-plain.txt"); wm=$(median "$OUT/wall-mcap.txt"); wv=$(median "$OUT/wall-view.txt")
ln=$(median "$OUT/launch-mcapn.txt"); wn=$(median "$OUT/wall-mcapn.txt")
load_after=$(cut -d' ' -f1-3 /proc/loadavg)
echo "launch steps/s plain: $(tr '\n' ' ' <"$OUT/launch-plain.txt")" >&2
echo "launch steps/s mcap:  $(tr '\n' ' ' <"$OUT/launch-mcap.txt")" >&2
echo "launch wall plain:    $(tr '\n' ' ' <"$OUT/wall-plain.txt")" >&2
echo "launch wall mcap:     $(tr '\n' ' ' <"$OUT/wall-mcap.txt")" >&2
echo "launch steps/s none:  $(tr '\n' ' ' <"$OUT/launch-mcapn.txt")" >&2
echo "launch wall none:     $(tr '\n' ' ' <"$OUT/wall-mcapn.txt")" >&2
echo "launch steps/s view:  $(tr '\n' ' ' <"$OUT/launch-view.txt")" >&2
echo "run steps/s plain:    $(tr '\n' ' ' <"$OUT/run-plain.txt")" >&2
echo "run steps/s mcap:     $(tr '\n' ' ' <"$OUT/run-mcap.txt")" >&2
echo "run steps/s none:     $(tr '\n' ' ' <"$OUT/run-mcapn.txt")" >&2
bytes=$(stat -c %s "$OUT/launch.mcap"); bytes_none=$(stat -c %s "$OUT/launch-none.mcap")
robots=$(python3 -c "import json; print(json.load(open('$OUT/plain/run.json'))['config']['agents'])")
python3 - "$lp" "$lm" "$lv" "$rp" "$rm_" "$bytes" "$wp" "$wm" "$wv" "$ln" "$wn" "$rn" "$bytes_none" "$robots" "$STEPS" "$REPEATS" "$load_before" "$load_after" <<'PY'
import sys
lp, lm, lv, rp, rm, b, wp, wm, wv, ln, wn, rn, bn = map(float, sys.argv[1:14]); robots, steps, reps = map(int, sys.argv[14:17])
load_before, load_after = sys.argv[17:19]
slower = lambda x, base: f"{100*(1-x/base):.0f} %"
print(f"### Recording and the live view (`scripts/bench-record.sh`, {steps} steps, median of {reps})\n")
print("| runtime | plain steps/s | `--mcap` (lz4) | slower | `--mcap-compression none` | slower | `--view` (no page) | slower |")
print("|---|---:|---:|---:|---:|---:|---:|---:|")
print(f"| `launch --lockstep` (run.json) | {lp:.0f} | {lm:.0f} | {slower(lm, lp)} | {ln:.0f} | {slower(ln, lp)} | {lv:.0f} | {slower(lv, lp)} |")
print(f"| `launch --lockstep` (whole command, wall) | {wp:.0f} | {wm:.0f} | {slower(wm, wp)} | {wn:.0f} | {slower(wn, wp)} | {wv:.0f} | {slower(wv, wp)} |")
print(f"| `run` (in-process) | {rp:.0f} | {rm:.0f} | {slower(rm, rp)} | {rn:.0f} | {slower(rn, rp)} | – | – |")
print(f"\nMCAP for {steps} steps × {robots} robots (robots' own estimates every 10 steps): LZ4 {b/1e6:.1f} MB = "
      f"{b/(steps*robots):.0f} bytes per robot-step; none {bn/1e6:.1f} MB = {bn/(steps*robots):.0f} bytes per robot-step.")
print(f"\nLoad average (1, 5, 15 min) before: {load_before}; after: {load_after}.")
PY
