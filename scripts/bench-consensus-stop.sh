#!/usr/bin/env bash
# The cost of the lockstep world's exact stop at consensus (it waits for every record once
# every node has been measured), side by side in one run: per pair, `swarmrank launch
# --lockstep` stopping at consensus (broughton, 8 agents, SEBS, seed 1: consensus at step
# 1 184) and the same launch with `--no-stop-at-consensus --steps 1184` (the same steps, no
# waits), interleaved. Prints launch.steps_per_s of both and the world's consensus_waits.
#
#   scripts/bench-consensus-stop.sh [PAIRS] [BIN_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."

PAIRS=${1:-5}
BIN=${2:-target/release}
OUT=$(mktemp -d /tmp/bench-consensus.XXXXXX)
trap 'rm -rf "$OUT"' EXIT
args=(--map broughton --agents 8 --seed 1 --no-picture --bin-dir "$BIN")

field() { # RUN_JSON EXPR
  python3 -c "import json,sys; d=json.load(open(sys.argv[1])); print($2)" "$1"
}

echo "nproc $(nproc); load before: $(cut -d' ' -f1-3 /proc/loadavg)"
"$BIN/swarmrank" launch --lockstep "${args[@]}" --steps 20000 --out "$OUT/probe" >/dev/null 2>&1
STEPS=$(field "$OUT/probe/run.json" "d['report']['steps_run']")
echo "consensus at step $STEPS"
echo "| pair | stop at consensus (steps/s) | consensus_waits | no stop, same steps (steps/s) |"
echo "|---|---|---|---|"
a=(); b=()
for i in $(seq 1 "$PAIRS"); do
  "$BIN/swarmrank" launch --lockstep "${args[@]}" --steps 20000 --out "$OUT/a" >/dev/null 2>&1
  "$BIN/swarmrank" launch --lockstep "${args[@]}" --steps "$STEPS" --no-stop-at-consensus \
    --out "$OUT/b" >/dev/null 2>&1
  ra=$(field "$OUT/a/run.json" "round(d['launch']['steps_per_s'])")
  wa=$(field "$OUT/a/run.json" "d['launch']['world']['summary']['consensus_waits']")
  rb=$(field "$OUT/b/run.json" "round(d['launch']['steps_per_s'])")
  echo "| $i | $ra | $wa | $rb |"
  a+=("$ra"); b+=("$rb")
done
median() { printf '%s\n' "$@" | sort -n | awk '{v[NR]=$1} END {print v[int((NR+1)/2)]}'; }
echo "| median | $(median "${a[@]}") | | $(median "${b[@]}") |"
