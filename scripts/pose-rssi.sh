#!/usr/bin/env bash
# Pose uncertainty on the RSSI field (issue 11, item 3): synthetic lobby trials (4 rovers,
# 600 s, seeds 1..SEEDS) whose rovers have a localisation error of per-axis std 0, 0.25, 0.5
# and 1 m (AR(1), 10 s); each trial replayed with naive and with pose-aware attribution.
# Writes experiments/results/pose/rssi.csv: per pose σ, attribution and estimator, the median
# over seeds of the final summed MSE (dBm²) and Spearman ρ.
#
#   scripts/pose-rssi.sh [SEEDS] [BIN_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."

SEEDS=${1:-10}
BIN=${2:-target/release}
WORK=$(mktemp -d /tmp/pose-rssi.XXXXXX)
trap 'rm -rf "$WORK"' EXIT
for sigma in 0 0.25 0.5 1; do
    trials=()
    for seed in $(seq 1 "$SEEDS"); do
        dir="$WORK/s$sigma/t$seed"
        "$BIN/swarmrank" synth-trial --out "$dir" --seed "$seed" --pose-sigma-m "$sigma" >/dev/null
        trials+=("$dir")
    done
    for attribution in naive pose-aware; do
        "$BIN/swarmrank" replay "${trials[@]}" --attribution "$attribution" --no-figure \
            --out "$WORK/out-$sigma-$attribution" >/dev/null 2>&1
    done
done
mkdir -p experiments/results/pose
python3 - "$WORK" experiments/results/pose/rssi.csv <<'PY'
import csv, statistics, sys
work, dest = sys.argv[1], sys.argv[2]
rows = []
for sigma in ["0", "0.25", "0.5", "1"]:
    for attribution in ["naive", "pose-aware"]:
        by = {}
        for r in csv.DictReader(open(f"{work}/out-{sigma}-{attribution}/replay.csv")):
            by.setdefault(r["estimator"], []).append(r)
        for est, rs in by.items():
            med = lambda k: statistics.median(float(r[k]) for r in rs if r[k] != "")
            rows.append({"pose_sigma_m": sigma, "attribution": attribution, "estimator": est,
                         "trials": len(rs), "mse_median": round(med("mse"), 4),
                         "spearman_median": round(med("spearman"), 4)})
with open(dest, "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
    w.writeheader()
    w.writerows(rows)
for r in rows:
    print(r)
PY
