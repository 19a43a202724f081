#!/usr/bin/env bash
# Fusion modes (issue 12): replica against GBP messages, in-process, side by side in one run.
#
#   scripts/bench-fusion-modes.sh
#   SIZES="8 32" STEPS=500 GRID_STEPS=30 scripts/bench-fusion-modes.sh
#
# Per map (broughton, then the generated 10 000-node `grid:100x100`), team size and fusion
# mode, two `swarmrank run`s with the same flags: a long one (STEPS, or GRID_STEPS on the
# grid) and a short one (SHORT steps). The stepping rate is
# `robots × (steps − SHORT) / (wall − wall_short)`: set-up (map, world fields), the final
# report (every robot's exact solve) and writing the files cancel out. Every run at nice 10,
# fixed κ = 450 (mode gbp refuses a learned one), no stop at consensus, no settle phase; on
# a grid SEBS gets a fixed `sebs_g2 = 1250` (its automatic G2 needs an N² metric closure).
# Memory from run.json's `report.fusion`: the fusion state's peak per robot and, in mode
# gbp, the statistics it holds besides it (`peak_table_bytes_per_robot`); and the process's
# peak RSS (/usr/bin/time). Prints a markdown table on stdout; details go to stderr.
# MEMORY_ONLY lists `map/robots/mode` cells run only short (memory figures, no rate): by
# default the replica of 128 robots on the grid, whose R × N tables take ~9 GB and whose
# every robot re-solves the whole 10 000-node graph per measurement learned.
# CELL_STEPS lists `map/robots/mode=steps` cells that run another step count than their map's
# (a slow mode at a large team with fewer steps).
# BIN overrides the binary (default: target/release/swarmrank, built here).
set -euo pipefail
cd "$(dirname "$0")/.."

SIZES=${SIZES:-"8 32 128"}
MODES=${MODES:-"replica gbp"}
MAPS=${MAPS:-"broughton grid:100x100"}
STEPS=${STEPS:-1000}
GRID_STEPS=${GRID_STEPS:-100}
SHORT=${SHORT:-10}
MEMORY_ONLY=${MEMORY_ONLY:-"grid:100x100/128/replica"}
CELL_STEPS=${CELL_STEPS:-}
if [ -z "${BIN:-}" ]; then
  CARGO_BUILD_JOBS=${CARGO_BUILD_JOBS:-1} cargo build --release --workspace --bins >&2
  BIN=target/release/swarmrank
fi
OUT=$(mktemp -d /tmp/bench-fusion.XXXXXX)
trap 'rm -rf "$OUT"' EXIT

echo "nproc $(nproc), $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2), $(free -g | awk '/Mem/ {print $2}') GB," \
  "load before $(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%FT%TZ), $(git rev-parse --short HEAD)" >&2
common=(--smoothness-kappa 450 --no-stop-at-consensus --settle-max-steps 0 --no-picture)

echo "sebs_g2 = 1250.0" >"$OUT/grid.toml"

# One run: wall seconds into $OUT/<tag>.wall, peak RSS (KiB) into $OUT/<tag>.rss.
one() {
  local tag=$1 map=$2 n=$3 mode=$4 steps=$5
  local s e extra=()
  case $map in grid:*) extra=(--config "$OUT/grid.toml") ;; esac
  s=$(date +%s.%N)
  nice -n 10 /usr/bin/time -f "%M" -o "$OUT/$tag.rss" "$BIN" run "${extra[@]}" "${common[@]}" --map "$map" \
    --agents "$n" --fusion "$mode" --steps "$steps" --out "$OUT/$tag" >/dev/null 2>"$OUT/$tag.err"
  e=$(date +%s.%N)
  echo "$s $e" | awk '{print $2 - $1}' >"$OUT/$tag.wall"
}

echo "| map | robots | fusion | steps | wall s (short run) | robot-steps/s | peak RSS MB | fusion state per robot (B) | peak_table_bytes_per_robot (B) | bytes/robot/step mean | max \\|mean − exact\\| at stop |"
echo "|---|---|---|---|---|---|---|---|---|---|---|"
for map in $MAPS; do
  for n in $SIZES; do
    for mode in $MODES; do
      steps=$STEPS
      case $map in grid:*) steps=$GRID_STEPS ;; esac
      for c in $CELL_STEPS; do
        [ "${c%=*}" = "$map/$n/$mode" ] && steps=${c#*=}
      done
      tag="${map//:/_}-$n-$mode"
      echo "== $map $n $mode: $steps steps (load $(cut -d' ' -f1 /proc/loadavg))" >&2
      long=$tag
      case " $MEMORY_ONLY " in
        *" $map/$n/$mode "*) long=$tag-short; steps=$SHORT ;;
        *) one "$tag" "$map" "$n" "$mode" "$steps" ;;
      esac
      one "$tag-short" "$map" "$n" "$mode" "$SHORT"
      python3 - "$OUT" "$long" "$tag-short" "$map" "$n" "$mode" "$steps" "$SHORT" <<'EOF'
import json, sys
out, tag, short_tag, map_, n, mode, steps, short = sys.argv[1:]
n, steps, short = int(n), int(steps), int(short)
wall = float(open(f"{out}/{tag}.wall").read())
wall_s = float(open(f"{out}/{short_tag}.wall").read())
rss = int(open(f"{out}/{tag}.rss").read().split()[-1]) / 1024
f = json.load(open(f"{out}/{tag}/run.json"))["report"]["fusion"]
if steps <= short:
    rate = "— (short run only)"
elif wall <= wall_s:
    rate = "— (too short to time)"
else:
    rate = f"{n * (steps - short) / (wall - wall_s):,.0f}"
err = f.get("max_abs_error_vs_centralised")
err = "—" if err is None else f"{err:.4f}"
print(f"| {map_} | {n} | {mode} | {steps} | {wall:.1f} ({wall_s:.1f}) | {rate} | {rss:,.0f} | "
      f"{f['peak_state_bytes_per_robot']:,} | {f['peak_table_bytes_per_robot']:,} | "
      f"{f['bytes_per_robot_step_mean']:.1f} | {err} |".replace(",", " "))
EOF
    done
  done
done
