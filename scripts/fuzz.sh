#!/usr/bin/env bash
# Long fuzz run (issue 5, "Bad input"): every target of tests/tests/fuzz.rs with CASES cases
# each (default 200 000), release build, then a table of executions and time per target.
#
#   scripts/fuzz.sh [CASES]                 e.g. nice -n 10 scripts/fuzz.sh 200000
#
# Environment: SWARMRANK_FUZZ_SEED=N replays a run (the seed of each target is printed; a long
# run draws one from the clock unless told),
# SWARMRANK_FUZZ_THREADS runs targets in parallel (default 1: per-target times stay honest
# on a shared machine), SWARMRANK_FUZZ_FILTER runs only targets whose test name contains it.
# Exits non-zero if any target found a failing input (the shrunk input is in the log).
set -euo pipefail

cases="${1:-200000}"
threads="${SWARMRANK_FUZZ_THREADS:-1}"
filter="${SWARMRANK_FUZZ_FILTER:-fuzz_}"
case "$cases" in
    '' | *[!0-9_]*) echo "usage: $0 [CASES]  (a whole number of cases per target)" >&2; exit 2 ;;
esac
cd "$(dirname "$0")/.."

echo "building the fuzz targets (release)..."
cargo test --release -p swarmrank-tests --test fuzz --no-run

log="$(mktemp -t swarmrank-fuzz.XXXXXX.log)"
echo "running ${cases} cases per target, ${threads} thread(s); log: ${log}"
start=$(date +%s.%N)
set +e
SWARMRANK_FUZZ_SEED="${SWARMRANK_FUZZ_SEED:-clock}" SWARMRANK_FUZZ_CASES="$cases" cargo test --release -p swarmrank-tests --test fuzz -- \
    --test-threads="$threads" --nocapture "$filter" >"$log" 2>&1
status=$?
set -e
end=$(date +%s.%N)

echo
printf '%-20s %12s %10s %10s\n' target executions seconds accepted
# With one test thread the harness output shares a line with libtest's "test x ... ".
grep -oE 'fuzz-target [^:]+: [0-9]+ executions in [0-9.]+ s, [0-9]+ accepted' "$log" | sed -E \
    's/^fuzz-target ([^:]+): ([0-9]+) executions in ([0-9.]+) s, ([0-9]+) accepted/\1 \2 \3 \4/' |
    sort | awk '{ printf "%-20s %12d %10.1f %10d\n", $1, $2, $3, $4; n += $2 }
                END { printf "%-20s %12d\n", "total", n }' || true
awk -v s="$start" -v e="$end" 'BEGIN { printf "wall time: %.1f s\n", e - s }'
echo "machine: $(nproc) cores, $(lscpu | sed -n 's/^Model name:[[:space:]]*//p' | head -1), kernel $(uname -r)"

if [ "$status" -ne 0 ]; then
    echo
    echo "FAILED (exit $status):"
    grep -E 'panicked|fuzz target .* failed|minimal failing input' "$log" || tail -n 40 "$log"
    exit "$status"
fi
echo "no failures"
