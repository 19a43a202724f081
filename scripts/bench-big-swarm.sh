#!/usr/bin/env bash
# Big swarms (issue 14): `swarmrank launch --lockstep` against the in-process `swarmrank run`
# at growing team sizes on broughton, side by side in one run.
#
#   scripts/bench-big-swarm.sh                    # 8 32 128 256 512 1024 agents, 100 steps
#   SIZES="8 32" STEPS=50 scripts/bench-big-swarm.sh
#
# Per size, the in-process run first, then the launch (same flags); both must write the same
# runs.csv (the launch's lockstep promise), else the script says so in the table.
# Figures: the wall time of each whole command (setup included) and the in-process peak RSS;
# the launch's start-up (`launch.startup_s`: from the command's start until every process was
# ready), its stepping rate (`launch.steps_per_s`), and memory: the sum of every process's
# peak RSS (world, agents, coordinator; shared memory mapped by several is counted in each)
# and the largest agent's.
# Prints a markdown table on stdout; details (and a degraded launch's problems) go to stderr. Needs `ulimit -n` ≥ 8 × agents.
set -euo pipefail
cd "$(dirname "$0")/.."

SIZES=${SIZES:-"8 32 128 256 512 1024"}
STEPS=${STEPS:-100}
cargo build --release --workspace --bins >&2
BIN=target/release/swarmrank
OUT=$(mktemp -d /tmp/bench-big.XXXXXX)
trap 'rm -rf "$OUT"' EXIT

echo "nproc $(nproc), $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2), $(free -g | awk '/Mem/ {print $2}') GB," \
  "ulimit -n $(ulimit -n), load before $(cut -d' ' -f1-3 /proc/loadavg)" >&2
common=(--map broughton --steps "$STEPS" --no-stop-at-consensus --no-picture)

echo "| agents | run wall (s) | run peak RSS (MB) | launch wall (s) | launch/run wall | start-up (s) | launch stepping (steps/s) | RSS all processes (MB) | largest agent (MB) | same runs.csv | exit |"
echo "|---|---|---|---|---|---|---|---|---|---|---|"
for n in $SIZES; do
  echo "== $n agents: run" >&2
  s=$(date +%s.%N)
  /usr/bin/time -f "%M" -o "$OUT/run$n.rss" "$BIN" run "${common[@]}" --agents "$n" --out "$OUT/run$n" >/dev/null 2>"$OUT/run$n.err"
  e=$(date +%s.%N)
  echo "== $n agents: launch (load $(cut -d' ' -f1 /proc/loadavg))" >&2
  code=0
  "$BIN" launch "${common[@]}" --agents "$n" --out "$OUT/launch$n" >/dev/null 2>"$OUT/launch$n.err" || code=$?
  same=no
  cmp -s "$OUT/run$n/runs.csv" "$OUT/launch$n/runs.csv" && same=yes
  python3 - "$OUT" "$n" "$STEPS" "$s" "$e" "$same" "$code" <<'EOF'
import json, sys
out, n, steps, s, e, same, code = sys.argv[1:]
steps = int(steps)
run_wall = float(e) - float(s)
run_rss = int(open(f"{out}/run{n}.rss").read().split()[-1]) / 1024
l = json.load(open(f"{out}/launch{n}/run.json"))["launch"]
def rss(p):
    st = p.get("stats") if "stats" in p else p
    return (st or {}).get("max_rss_kib", 0) / 1024
agents = [rss(a) for a in l["agents"]]
world = (l["world"].get("summary") or {}).get("stats") or {}
total = sum(agents) + l["coordinator"]["max_rss_kib"] / 1024 + world.get("max_rss_kib", 0) / 1024
sps = l.get("steps_per_s") or 0
for problem in l.get("problems", []):
    print(f"  {n} agents: problem: {problem}", file=sys.stderr)
print(f"| {n} | {run_wall:.1f} | {run_rss:.0f} | {l['wall_s']:.1f} | {l['wall_s'] / run_wall:.2f} | "
      f"{l.get('startup_s') or float('nan'):.1f} | {sps:.2f} | {total:.0f} | "
      f"{max(agents):.1f} | {same} | {code} |")
EOF
done
echo "load after $(cut -d' ' -f1-3 /proc/loadavg)" >&2
