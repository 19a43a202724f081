#!/usr/bin/env bash
# The cost of learning the model (κ and σ refits, issue 11), side by side in one run: per pair,
# `swarmrank run` with the default `--smoothness-kappa auto` and with `--preset paper` (κ = 1
# fixed: no refits), interleaved, on broughton (163 nodes: a dense Cholesky per evidence
# evaluation is the cost) with the same seed and a fixed number of steps. Prints the wall
# seconds of both and the refits the first agent made.
#
#   scripts/bench-auto-kappa.sh [PAIRS] [AGENTS] [STEPS] [BIN_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."

PAIRS=${1:-5}
AGENTS=${2:-16}
STEPS=${3:-3000}
BIN=${4:-target/release}
OUT=$(mktemp -d /tmp/bench-auto-kappa.XXXXXX)
trap 'rm -rf "$OUT"' EXIT
args=(--map broughton --agents "$AGENTS" --seed 1 --steps "$STEPS" --no-stop-at-consensus
  --no-picture)

wall() { # OUT_DIR ARGS...: seconds of one run
  local dir=$1; shift
  local t0 t1
  t0=$(date +%s.%N)
  "$BIN/swarmrank" run "${args[@]}" "$@" --out "$dir" >/dev/null 2>&1
  t1=$(date +%s.%N)
  python3 -c "print(round($t1 - $t0, 2))"
}

echo "nproc $(nproc); load before: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "broughton, $AGENTS agents, $STEPS steps"
echo "| pair | auto (s) | paper, κ = 1 (s) |"
echo "|---|---|---|"
a=(); b=()
for i in $(seq 1 "$PAIRS"); do
  ta=$(wall "$OUT/a" --smoothness-kappa auto)
  tb=$(wall "$OUT/b" --preset paper)
  echo "| $i | $ta | $tb |"
  a+=("$ta"); b+=("$tb")
done
median() { printf '%s\n' "$@" | sort -n | awk '{v[NR]=$1} END {print v[int((NR+1)/2)]}'; }
echo "| median | $(median "${a[@]}") | $(median "${b[@]}") |"
refits=$(awk -F, 'NR > 1 && $2 == 0' "$OUT/a/calibration.csv" | tail -1)
echo "agent 0's last calibration row (step, agent, kappa, sigma, ...): $refits"
