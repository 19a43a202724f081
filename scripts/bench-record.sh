#!/usr/bin/env bash
# Cost of watching a run (issue 13): lockstep `launch` and in-process `run` with and without
# `--mcap`, and `launch --view` at full speed with no page open; the MCAP bytes per
# robot-step. Runs alternate (plain, mcap, view) so the three see the same machine load; the
# median of REPEATS pairs is reported. Also checks that runs.csv is the same with and without.
#
#   scripts/bench-record.sh            # 10 000 steps, 5 repeats (about 2 minutes)
#   QUICK=1 scripts/bench-record.sh    # 3 000 steps, 3 repeats
#
# Prints a markdown section for BENCHMARKS.md on stdout; details go to stderr.
set -euo pipefail
cd "$(dirname "$0")/.."

QUICK=${QUICK:-0}
if [[ $QUICK == 1 ]]; then STEPS=3000; REPEATS=3; else STEPS=10000; REPEATS=5; fi
cargo build --release --workspace --bins >&2
BIN=target/release/swarmrank
OUT=$(mktemp -d /tmp/bench-record.XXXXXX)
trap 'rm -rf "$OUT"' EXIT
common=(--steps "$STEPS" --no-stop-at-consensus --no-picture)
port=$((20000 + RANDOM % 20000))

launch_sps() { python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['launch']['steps_per_s'])" "$1/run.json"; }
timed() { local s e; s=$(date +%s.%N); "$@" >/dev/null 2>&1; e=$(date +%s.%N); python3 -c "print($STEPS/($e-$s))"; }

for i in $(seq "$REPEATS"); do
  echo "== repeat $i" >&2
  "$BIN" launch --lockstep --out "$OUT/plain" "${common[@]}" >/dev/null 2>&1
  launch_sps "$OUT/plain" >>"$OUT/launch-plain.txt"
  "$BIN" launch --lockstep --out "$OUT/mcap" --mcap "$OUT/launch.mcap" "${common[@]}" >/dev/null 2>&1
  launch_sps "$OUT/mcap" >>"$OUT/launch-mcap.txt"
  cmp -s "$OUT/plain/runs.csv" "$OUT/mcap/runs.csv" || { echo "runs.csv differs with --mcap" >&2; exit 1; }
  "$BIN" launch --lockstep --out "$OUT/view" --view --view-port "$port" --view-speed max --view-hold 0 "${common[@]}" >/dev/null 2>&1
  launch_sps "$OUT/view" >>"$OUT/launch-view.txt"
  cmp -s "$OUT/plain/runs.csv" "$OUT/view/runs.csv" || { echo "runs.csv differs with --view" >&2; exit 1; }
  timed "$BIN" run --out "$OUT/rplain" "${common[@]}" >>"$OUT/run-plain.txt"
  timed "$BIN" run --out "$OUT/rmcap" --mcap "$OUT/run.mcap" "${common[@]}" >>"$OUT/run-mcap.txt"
done

median() { sort -g "$1" | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
lp=$(median "$OUT/launch-plain.txt"); lm=$(median "$OUT/launch-mcap.txt"); lv=$(median "$OUT/launch-view.txt")
rp=$(median "$OUT/run-plain.txt"); rm_=$(median "$OUT/run-mcap.txt")
bytes=$(stat -c %s "$OUT/launch.mcap")
robots=$(python3 -c "import json; print(json.load(open('$OUT/plain/run.json'))['config']['agents'])")
python3 - "$lp" "$lm" "$lv" "$rp" "$rm_" "$bytes" "$robots" "$STEPS" "$REPEATS" <<'PY'
import sys
lp, lm, lv, rp, rm, b = map(float, sys.argv[1:7]); robots, steps, reps = map(int, sys.argv[7:])
print(f"### Recording and the live view (`scripts/bench-record.sh`, {steps} steps, median of {reps})\n")
print("| runtime | plain steps/s | with `--mcap` | slower | `--view` (no page) | slower |")
print("|---|---:|---:|---:|---:|---:|")
print(f"| `launch --lockstep` | {lp:.0f} | {lm:.0f} | {100*(1-lm/lp):.0f} % | {lv:.0f} | {100*(1-lv/lp):.0f} % |")
print(f"| `run` (in-process) | {rp:.0f} | {rm:.0f} | {100*(1-rm/rp):.0f} % | – | – |")
print(f"\nMCAP: {b/1e6:.1f} MB for {steps} steps × {robots} robots = {b/(steps*robots):.0f} bytes per robot-step "
      "(LZ4 chunks, robots' own estimates every 10 steps).")
PY
