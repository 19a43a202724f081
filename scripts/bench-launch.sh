#!/usr/bin/env bash
# Benchmarks of the multi-process runtime (`swarmrank launch`), issue 4.
#
#   scripts/bench-launch.sh            # full set (about 2 minutes)
#   QUICK=1 scripts/bench-launch.sh    # shorter runs
#
# Measures, on cumberland with 8 agents (SEBS, the default condition):
#   1. lockstep steps/s (pipelined world, and SWARMRANK_PIPELINE=0 = plain per-step barrier),
#      against the in-process `swarmrank run` on the same steps; where the CPU goes
#      (per-process CPU time, wake-ups and context switches per step);
#   2. agent-to-agent message latency (one way, `gbp` bus) p50/p99 in realtime mode;
#   3. CPU and peak RSS per agent at `--realtime 10`.
# Every figure comes from the run.json files (`launch` section) the runs write.
# Prints a markdown section for BENCHMARKS.md on stdout; details go to stderr.
set -euo pipefail
cd "$(dirname "$0")/.."

QUICK=${QUICK:-0}
if [[ $QUICK == 1 ]]; then
  LOCK_STEPS=5000; REPEATS=2; RT100_STEPS=500; RT10_STEPS=100
else
  LOCK_STEPS=20000; REPEATS=3; RT100_STEPS=1500; RT10_STEPS=300
fi

cargo build --release --workspace --bins >&2
BIN=target/release/swarmrank
OUT=$(mktemp -d /tmp/bench-launch.XXXXXX)
trap 'rm -rf "$OUT"' EXIT

echo "== machine" >&2
{
  echo "nproc: $(nproc)"
  lscpu | head -n 15
  echo "kernel: $(uname -sr)"
  echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
} >"$OUT/machine.txt"
cat "$OUT/machine.txt" >&2

common=(--steps "$LOCK_STEPS" --no-stop-at-consensus --no-picture)

echo "== in-process reference ($LOCK_STEPS steps)" >&2
for i in $(seq "$REPEATS"); do
  s=$(date +%s.%N)
  "$BIN" run --out "$OUT/run$i" "${common[@]}" >/dev/null
  e=$(date +%s.%N)
  python3 -c "print(f'{$LOCK_STEPS/($e-$s):.0f}')" >>"$OUT/inproc.txt"
done

for depth in 8 0; do
  echo "== lockstep, pipeline $depth ($LOCK_STEPS steps)" >&2
  for i in $(seq "$REPEATS"); do
    SWARMRANK_PIPELINE=$depth "$BIN" launch --lockstep --out "$OUT/lock${depth}_$i" "${common[@]}" >/dev/null
    cmp -s "$OUT/run1/runs.csv" "$OUT/lock${depth}_$i/runs.csv" || { echo "runs.csv differs from run!" >&2; exit 1; }
  done
done

echo "== realtime 100 Hz ($RT100_STEPS steps)" >&2
"$BIN" launch --realtime 100 --out "$OUT/rt100" --steps "$RT100_STEPS" --no-stop-at-consensus --no-picture >/dev/null
echo "== realtime 10 Hz ($RT10_STEPS steps)" >&2
"$BIN" launch --realtime 10 --out "$OUT/rt10" --steps "$RT10_STEPS" --no-stop-at-consensus --no-picture >/dev/null

echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)" >>"$OUT/machine.txt"
python3 - "$OUT" "$LOCK_STEPS" "$REPEATS" <<'EOF'
import json, statistics, sys, os
out, steps, repeats = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
def load(name):
    return json.load(open(os.path.join(out, name, "run.json")))
inproc = [float(x) for x in open(os.path.join(out, "inproc.txt")).read().split()]
machine = open(os.path.join(out, "machine.txt")).read().rstrip()

def cpu(s):
    return s["user_cpu_s"] + s["sys_cpu_s"]

print("## Multi-process runtime (issue 4)")
print()
print("`scripts/bench-launch.sh` (release build); cumberland, 8 agents, SEBS, seed 1, default noise.")
print("Every figure is read from the runs' `run.json` (`launch` section).")
print()
print("```text")
print(machine)
print("```")
print()
print(f"### Lockstep throughput ({steps} steps, no stop at consensus, {repeats} runs each)")
print()
print("| execution | steps/s (runs) | median | best |")
print("|---|---|---|---|")
print(f"| in-process `swarmrank run` (whole command, incl. setup and CSV) | {', '.join(f'{x:.0f}' for x in inproc)} | {statistics.median(inproc):.0f} | {max(inproc):.0f} |")
rows = {}
for depth in (8, 0):
    runs = [load(f"lock{depth}_{i}") for i in range(1, repeats + 1)]
    sps = [r["launch"]["steps_per_s"] for r in runs]
    rows[depth] = runs
    label = "`launch --lockstep`, pipelined world (default)" if depth else "`launch --lockstep`, `SWARMRANK_PIPELINE=0` (plain barrier)"
    print(f"| {label} | {', '.join(f'{x:.0f}' for x in sps)} | {statistics.median(sps):.0f} | {max(sps):.0f} |")
print()
print("runs.csv of every lockstep run was byte-identical to the in-process run (checked by the script).")
print()
print("Where the time goes (median run of each; CPU seconds over the whole run, per step in µs):")
print()
print("| | world CPU | 8 agents CPU | coordinator CPU | world wake-ups/step | agent wake-ups/step (sum) | agent vol. ctx switches/step (sum) | wall s |")
print("|---|---|---|---|---|---|---|---|")
for depth, runs in rows.items():
    r = sorted(runs, key=lambda r: r["launch"]["steps_per_s"])[len(runs)//2]
    L = r["launch"]
    w = L["world"]["summary"]["stats"]
    ags = [a["stats"] for a in L["agents"] if a["stats"]]
    n = r["report"]["steps_run"]
    us = lambda x: f"{x:.2f} s ({x/n*1e6:.0f} µs)"
    print(f"| pipeline {depth} | {us(cpu(w))} | {us(sum(cpu(a) for a in ags))} | {us(cpu(L['coordinator']))} | "
          f"{w['wakeups']/n:.2f} | {sum(a['wakeups'] for a in ags)/n:.2f} | {sum(a['voluntary_switches'] for a in ags)/n:.2f} | {L['wall_s']:.2f} |")
print()

def latency_rows(name, label):
    r = load(name)
    L = r["launch"]
    ags = [a["stats"] for a in L["agents"] if a["stats"]]
    g = [a["gbp_latency"] for a in ags if a["gbp_latency"]["count"]]
    d = [a["down_latency"] for a in ags if a["down_latency"]["count"]]
    cnt = sum(x["count"] for x in g)
    p50 = statistics.median(x["p50_us"] for x in g) if g else float("nan")
    p99 = max(x["p99_us"] for x in g) if g else float("nan")
    p99m = statistics.median(x["p99_us"] for x in g) if g else float("nan")
    dp50 = statistics.median(x["p50_us"] for x in d) if d else float("nan")
    dp99 = statistics.median(x["p99_us"] for x in d) if d else float("nan")
    print(f"| {label} | {cnt} | {p50:.0f} µs | {p99m:.0f} µs (worst agent {p99:.0f} µs) | {dp50:.0f} / {dp99:.0f} µs |")
    return r

print("### Realtime mode: message latency")
print()
print("One way, sender's `send` to receiver's `receive` (CLOCK_MONOTONIC in the iceoryx2 user header),")
print("WaitSet wake-ups, no busy loop. p50 is the median over agents of each agent's p50; p99 likewise.")
print()
print("| run | agent→agent messages | p50 | p99 | world→agent frames p50 / p99 |")
print("|---|---|---|---|---|")
latency_rows("rt100", "`--realtime 100`")
rt10 = latency_rows("rt10", "`--realtime 10`")
print()
print("### Resources at `--realtime 10`")
print()
L = rt10["launch"]
print("| process | CPU (% of one core) | peak RSS | wake-ups/s |")
print("|---|---|---|---|")
for a in L["agents"]:
    s = a["stats"]
    if not s:
        continue
    print(f"| agent {a['id']} | {100*cpu(s)/s['wall_s']:.2f} % | {s['max_rss_kib']/1024:.1f} MiB | {s['wakeups']/s['wall_s']:.1f} |")
w = L["world"]["summary"]["stats"]
print(f"| world | {100*cpu(w)/w['wall_s']:.2f} % | {w['max_rss_kib']/1024:.1f} MiB | {w['wakeups']/w['wall_s']:.1f} |")
c = L["coordinator"]
print(f"| coordinator | {100*cpu(c)/c['wall_s']:.2f} % | {c['max_rss_kib']/1024:.1f} MiB | {c['wakeups']/c['wall_s']:.1f} |")
EOF
