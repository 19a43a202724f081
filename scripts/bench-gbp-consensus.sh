#!/usr/bin/env bash
# Consensus step of the GBP estimator, replica against mode gbp, in-process (deterministic:
# no pairing needed, the load does not change it).
#
#   BIN=target/release/swarmrank scripts/bench-gbp-consensus.sh
#   SEEDS="1 2 3" LOSSES="0 0.5" AGENTS=32 MAP=broughton scripts/bench-gbp-consensus.sh
#
# Per loss, fusion mode and seed one `swarmrank run` (κ = 450, STEPS steps, stopping at
# consensus); prints one markdown row per loss and mode: the GBP estimator's consensus step
# per seed and the mean bytes per robot-step sent (run.json's `report.fusion`).
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-target/release/swarmrank}
SEEDS=${SEEDS:-"1 2 3"}
LOSSES=${LOSSES:-"0 0.5"}
MODES=${MODES:-"replica gbp"}
AGENTS=${AGENTS:-32}
MAP=${MAP:-broughton}
STEPS=${STEPS:-3000}
OUT=$(mktemp -d /tmp/bench-gbp-consensus.XXXXXX)
trap 'rm -rf "$OUT"' EXIT
echo "load before $(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%FT%TZ)" >&2
echo "| loss | fusion | consensus step, seeds ${SEEDS// / \/ } | bytes per robot-step, seeds ${SEEDS// / \/ } |"
echo "|---|---|---|---|"
for loss in $LOSSES; do
  for mode in $MODES; do
    steps=() bytes=()
    for seed in $SEEDS; do
      nice -n 10 "$BIN" run --map "$MAP" --agents "$AGENTS" --seed "$seed" --steps "$STEPS" \
        --fusion "$mode" --smoothness-kappa 450 --loss "$loss" --no-picture \
        --out "$OUT/run" >/dev/null 2>"$OUT/err" || { cat "$OUT/err" >&2; exit 1; }
      steps+=("$(awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i == "consensus_step") c = i }
                          $3 == "gbp" { print $c }' "$OUT/run/runs.csv")")
      bytes+=("$(python3 -c 'import json, sys
r = json.load(open(sys.argv[1]))["report"]["fusion"]
print("%.0f" % r["bytes_per_robot_step_mean"])' "$OUT/run/run.json")")
      rm -rf "$OUT/run"
    done
    echo "| $loss | $mode | $(IFS=/; echo "${steps[*]}" | sed 's#/# / #g') | $(IFS=/; echo "${bytes[*]}" | sed 's#/# / #g') |"
  done
done
