#!/usr/bin/env bash
# Fusion mode gbp, two builds side by side (a baseline and a candidate), in-process, in
# interleaved pairs so a shared machine's load falls on both alike.
#
#   BASE=/path/to/old/swarmrank NEW=target/release/swarmrank scripts/bench-gbp-pairs.sh
#   CELLS="broughton/128/3000 grid:100x100/128/60" REPEAT=3 scripts/bench-gbp-pairs.sh
#
# Per cell `map/robots/steps` and repetition: base long, new long, base short, new short
# (SHORT steps), each `swarmrank run --fusion gbp` with the flags of
# scripts/bench-fusion-modes.sh (κ = 450, no stop at consensus, no settle, seed 1; on a grid
# `sebs_g2 = 1250`). Rate = `robots × (steps − SHORT) / (cpu − cpu_short)`, cpu being the
# process's user + system seconds (`/usr/bin/time`; on a machine shared by many jobs the
# wall clock mostly measures the queue for a core): set-up, the final report and the files
# cancel out. Prints one markdown row per cell and build: the median rate over REPEAT pairs
# and its range.
set -euo pipefail
cd "$(dirname "$0")/.."
: "${BASE:?BASE=path of the baseline swarmrank}"
NEW=${NEW:-target/release/swarmrank}
CELLS=${CELLS:-"broughton/128/3000 broughton/1024/400 grid:100x100/128/60"}
REPEAT=${REPEAT:-3}
SHORT=${SHORT:-10}
OUT=$(mktemp -d /tmp/bench-gbp-pairs.XXXXXX)
trap 'rm -rf "$OUT"' EXIT
echo "sebs_g2 = 1250.0" >"$OUT/grid.toml"
echo "load before $(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%FT%TZ)" >&2
common=(--fusion gbp --smoothness-kappa 450 --no-stop-at-consensus --settle-max-steps 0 --no-picture)

# CPU seconds (user + system) of one run.
wall() {
  local bin=$1 map=$2 n=$3 steps=$4 extra=()
  case $map in grid:*) extra=(--config "$OUT/grid.toml") ;; esac
  nice -n 10 /usr/bin/time -f "%U %S" -o "$OUT/cpu" "$bin" run "${extra[@]}" "${common[@]}" \
    --map "$map" --agents "$n" --steps "$steps" --out "$OUT/run" >/dev/null 2>"$OUT/err"
  rm -rf "$OUT/run"
  awk '{print $1 + $2}' "$OUT/cpu"
}

echo "| map | robots | steps | build | robot-steps/s, median [range] of $REPEAT pairs |"
echo "|---|---|---|---|---|"
for cell in $CELLS; do
  IFS=/ read -r map n steps <<<"$cell"
  : >"$OUT/base.rates"
  : >"$OUT/new.rates"
  for _ in $(seq "$REPEAT"); do
    bl=$(wall "$BASE" "$map" "$n" "$steps")
    nl=$(wall "$NEW" "$map" "$n" "$steps")
    bs=$(wall "$BASE" "$map" "$n" "$SHORT")
    ns=$(wall "$NEW" "$map" "$n" "$SHORT")
    echo "$n $steps $SHORT $bl $bs" | awk '{print $1 * ($2 - $3) / ($4 - $5)}' >>"$OUT/base.rates"
    echo "$n $steps $SHORT $nl $ns" | awk '{print $1 * ($2 - $3) / ($4 - $5)}' >>"$OUT/new.rates"
    echo "== $cell: base $bl s ($bs s short), new $nl s ($ns s short), load $(cut -d' ' -f1 /proc/loadavg)" >&2
  done
  for build in base new; do
    sort -g "$OUT/$build.rates" | awk -v map="$map" -v n="$n" -v steps="$steps" -v b="$build" '
      { r[NR] = $1 }
      END { m = (NR % 2) ? r[(NR + 1) / 2] : (r[NR / 2] + r[NR / 2 + 1]) / 2;
            printf "| %s | %s | %s | %s | %.0f [%.0f – %.0f] |\n", map, n, steps, b, m, r[1], r[NR] }'
  done
done
