#!/usr/bin/env bash
# Big swarms: `swarmrank launch --lockstep` against the in-process `swarmrank run` at growing
# team sizes on broughton, side by side: PAIRS interleaved pairs per size (the order of the
# two alternates from pair to pair, so a load that changes during a size hits both alike).
#
#   scripts/bench-big-swarm.sh                         # 8 32 128 256 512 1024 agents, 5 pairs
#   SIZES="8 32" PAIRS=3 STEPS=50 scripts/bench-big-swarm.sh
#   SIZES=1024 PAIRS=1 STEPS=20 FUSION="--fusion gbp --smoothness-kappa 450 --robust none" \
#     scripts/bench-big-swarm.sh
#   SIZES=4096 PAIRS=1 STEPS=5 MAP=grid:100x100 scripts/bench-big-swarm.sh   # ulimit -n ≥ 65536
#
# Both commands of a pair must write the same runs.csv (the launch's lockstep promise); the
# table says how many pairs did. Figures per command: the wall time of the whole command
# (setup included) and the in-process peak RSS; for the launch its start-up
# (`launch.startup_s`: from the command's start until every process was ready), its stepping
# rate (`launch.steps_per_s`), the sum of every process's peak RSS (world, agents,
# coordinator; shared memory mapped by several is counted in each) and the largest agent's.
# Each cell is the median over the pairs with [min–max]. The load average is printed before
# and after each size (on stderr with the details; the table goes to stdout).
set -euo pipefail
cd "$(dirname "$0")/.."

SIZES=${SIZES:-"8 32 128 256 512 1024"}
STEPS=${STEPS:-100}
PAIRS=${PAIRS:-5}
MAP=${MAP:-broughton}
FUSION=${FUSION:-}
cargo build --release --workspace --bins >&2
BIN=${CARGO_TARGET_DIR:-target}/release/swarmrank
OUT=$(mktemp -d /tmp/bench-big.XXXXXX)
trap 'rm -rf "$OUT"' EXIT

echo "nproc $(nproc), $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2), $(free -g | awk '/Mem/ {print $2}') GB," \
  "ulimit -n $(ulimit -n), map $MAP, $STEPS steps, $PAIRS pairs, fusion ${FUSION:-default}" >&2
# shellcheck disable=SC2206
common=(--map "$MAP" --steps "$STEPS" --no-stop-at-consensus --no-picture $FUSION)

run_one() { # run_one N PAIR
  local n=$1 i=$2 s e
  s=$(date +%s.%N)
  /usr/bin/time -f "%M" -o "$OUT/run$n.$i.rss" "$BIN" run "${common[@]}" --agents "$n" \
    --out "$OUT/run$n.$i" >/dev/null 2>"$OUT/run$n.$i.err"
  e=$(date +%s.%N)
  echo "$s $e" >"$OUT/run$n.$i.wall"
}

launch_one() { # launch_one N PAIR
  local n=$1 i=$2 code=0
  "$BIN" launch "${common[@]}" --agents "$n" --out "$OUT/launch$n.$i" >/dev/null \
    2>"$OUT/launch$n.$i.err" || code=$?
  echo "$code" >"$OUT/launch$n.$i.code"
}

for n in $SIZES; do
  echo "== $n agents (load $(cut -d' ' -f1-3 /proc/loadavg))" >&2
  for i in $(seq 1 "$PAIRS"); do
    if (( i % 2 )); then run_one "$n" "$i"; launch_one "$n" "$i"
    else launch_one "$n" "$i"; run_one "$n" "$i"; fi
    echo "   pair $i done (load $(cut -d' ' -f1 /proc/loadavg))" >&2
  done
  echo "   after $n agents: load $(cut -d' ' -f1-3 /proc/loadavg)" >&2
done

python3 - "$OUT" "$PAIRS" "$SIZES" <<'EOF'
import filecmp, json, statistics, sys
out, pairs, sizes = sys.argv[1], int(sys.argv[2]), sys.argv[3].split()

def cell(xs, fmt="{:.1f}"):
    xs = [x for x in xs if x is not None]
    if not xs:
        return "–"
    med = fmt.format(statistics.median(xs))
    return med if len(xs) == 1 else f"{med} [{fmt.format(min(xs))}–{fmt.format(max(xs))}]"

print("| agents | pairs | run wall (s) | launch wall (s) | launch/run wall | start-up (s) "
      "| launch stepping (steps/s) | run peak RSS (MB) | RSS all processes (MB) "
      "| largest agent (MB) | same runs.csv | exits |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|")
for n in sizes:
    rows = []
    for i in range(1, pairs + 1):
        s, e = map(float, open(f"{out}/run{n}.{i}.wall").read().split())
        r = {"run_wall": e - s,
             "run_rss": int(open(f"{out}/run{n}.{i}.rss").read().split()[-1]) / 1024,
             "code": int(open(f"{out}/launch{n}.{i}.code").read())}
        try:
            l = json.load(open(f"{out}/launch{n}.{i}/run.json"))["launch"]
        except (OSError, ValueError):
            rows.append(r)
            continue
        agents = [(a.get("stats") or {}).get("max_rss_kib", 0) / 1024 for a in l["agents"]]
        world = ((l["world"].get("summary") or {}).get("stats") or {}).get("max_rss_kib", 0)
        r.update(launch_wall=l["wall_s"], startup=l.get("startup_s"),
                 sps=l.get("steps_per_s"), largest=max(agents),
                 total=sum(agents) + (l["coordinator"]["max_rss_kib"] + world) / 1024,
                 same=filecmp.cmp(f"{out}/run{n}.{i}/runs.csv",
                                  f"{out}/launch{n}.{i}/runs.csv", shallow=False))
        for problem in l.get("problems", []):
            print(f"  {n} agents, pair {i}: problem: {problem}", file=sys.stderr)
        rows.append(r)
    get = lambda k: [r.get(k) for r in rows]
    ratio = [r["launch_wall"] / r["run_wall"] for r in rows if "launch_wall" in r]
    same = sum(1 for r in rows if r.get("same"))
    codes = ",".join(str(c) for c in sorted(set(get("code"))))
    print(f"| {n} | {len(rows)} | {cell(get('run_wall'))} | {cell(get('launch_wall'))} "
          f"| {cell(ratio, '{:.2f}')} | {cell(get('startup'))} | {cell(get('sps'), '{:.2f}')} "
          f"| {cell(get('run_rss'), '{:.0f}')} | {cell(get('total'), '{:.0f}')} "
          f"| {cell(get('largest'))} | {same} of {len(rows)} | {codes} |")
EOF
echo "load after $(cut -d' ' -f1-3 /proc/loadavg)" >&2
