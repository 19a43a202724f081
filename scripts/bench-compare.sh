#!/usr/bin/env bash
# Two builds side by side (issue 10: "no regression" from the world core), paired and
# interleaved so the shared machine's load hits both alike:
#
#   scripts/bench-compare.sh OLD_BIN_DIR [NEW_BIN_DIR] [PAIRS]
#
# OLD_BIN_DIR / NEW_BIN_DIR hold `swarmrank`, `swarmrank-world` and `swarmrank-agent` (e.g. a
# `target/release` of an older commit built in a git worktree; NEW defaults to this tree's
# target/release). Per pair, on cumberland, 8 agents, SEBS, seed 1, 10 000 steps, no stop at
# consensus, all estimators: the in-process `swarmrank run` (steps / wall time of the whole
# command, setup and CSV output included) and `swarmrank launch --lockstep` (the run.json's
# `launch.steps_per_s`), old then new. Prints one row per pair and the medians; also checks
# that both builds wrote the same runs.csv.
set -euo pipefail
cd "$(dirname "$0")/.."

OLD=${1:?usage: $0 OLD_BIN_DIR [NEW_BIN_DIR] [PAIRS]}
NEW=${2:-target/release}
PAIRS=${3:-5}
STEPS=10000
OUT=$(mktemp -d /tmp/bench-compare.XXXXXX)
trap 'rm -rf "$OUT"' EXIT
args=(--steps "$STEPS" --no-stop-at-consensus --no-picture --seed 1)

run_rate() { # BIN_DIR OUT -> steps/s of the whole in-process command
  local t0 t1
  t0=$(date +%s.%N)
  "$1/swarmrank" run "${args[@]}" --out "$2" >/dev/null
  t1=$(date +%s.%N)
  python3 -c "print(round($STEPS / ($t1 - $t0)))"
}

launch_rate() { # BIN_DIR OUT -> launch.steps_per_s
  "$1/swarmrank" launch --lockstep --bin-dir "$1" "${args[@]}" --out "$2" >/dev/null 2>&1
  python3 -c "import json,sys; print(round(json.load(open(sys.argv[1]))['launch']['steps_per_s']))" "$2/run.json"
}

echo "nproc $(nproc); load before: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "| pair | run old | run new | launch old | launch new | launch/run old | launch/run new |"
echo "|---|---|---|---|---|---|---|"
for i in $(seq 1 "$PAIRS"); do
  ro=$(run_rate "$OLD" "$OUT/ro")
  rn=$(run_rate "$NEW" "$OUT/rn")
  lo=$(launch_rate "$OLD" "$OUT/lo")
  ln=$(launch_rate "$NEW" "$OUT/ln")
  cmp -s "$OUT/ro/runs.csv" "$OUT/rn/runs.csv" || echo "warning: runs.csv differs between the builds" >&2
  cmp -s "$OUT/rn/runs.csv" "$OUT/ln/runs.csv" || echo "warning: new run and launch differ" >&2
  echo "$i $ro $rn $lo $ln" >>"$OUT/pairs.txt"
  python3 -c "print(f'| $i | $ro | $rn | $lo | $ln | {$lo/$ro:.2f} | {$ln/$rn:.2f} |')"
done
python3 - "$OUT/pairs.txt" <<'EOF'
import statistics, sys
rows = [list(map(float, l.split()[1:])) for l in open(sys.argv[1])]
med = [statistics.median(c) for c in zip(*rows)]
ratio_old = statistics.median(r[2] / r[0] for r in rows)
ratio_new = statistics.median(r[3] / r[1] for r in rows)
print(f"| median | {med[0]:.0f} | {med[1]:.0f} | {med[2]:.0f} | {med[3]:.0f} | {ratio_old:.2f} | {ratio_new:.2f} |")
EOF
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
