#!/usr/bin/env bash
# Pose uncertainty on the RSSI field (issue 11, item 3): synthetic lobby trials (4 rovers,
# 600 s, seeds 1..SEEDS) whose rovers have a localisation error of per-axis std 0, 0.25, 0.5
# and 1 m (AR(1), 10 s); each trial replayed with naive, pose-aware and joint attribution.
# Writes experiments/results/pose/rssi.csv: per pose σ, attribution and estimator, the median
# over seeds of the final summed MSE (dBm²) and Spearman ρ; and
# experiments/results/pose/offsets.csv: per pose σ, the joint model's offsets against the
# trials' true pose errors (RMS error of the estimate and of the prior's 0, per axis).
#
# TAU_S (default 10) is the error's correlation time, given to the trials and to the joint
# model; with another value the files are rssi-tau<TAU_S>.csv and offsets-tau<TAU_S>.csv.
#
#   scripts/pose-rssi.sh [SEEDS] [BIN_DIR] [TAU_S]
set -euo pipefail
cd "$(dirname "$0")/.."

SEEDS=${1:-10}
BIN=${2:-target/release}
TAU=${3:-10}
SUFFIX=""
if [ "$TAU" != 10 ]; then SUFFIX="-tau$TAU"; fi
WORK=$(mktemp -d /tmp/pose-rssi.XXXXXX)
trap 'rm -rf "$WORK"' EXIT
for sigma in 0 0.25 0.5 1; do
    trials=()
    for seed in $(seq 1 "$SEEDS"); do
        dir="$WORK/s$sigma/t$seed"
        "$BIN/swarmrank" synth-trial --out "$dir" --seed "$seed" --pose-sigma-m "$sigma" \
            --pose-tau-s "$TAU" >/dev/null
        trials+=("$dir")
    done
    for attribution in naive pose-aware joint; do
        "$BIN/swarmrank" replay "${trials[@]}" --attribution "$attribution" --no-figure \
            --pose-tau-s "$TAU" \
            --out "$WORK/out-$sigma-$attribution" >/dev/null 2>&1
    done
done
mkdir -p experiments/results/pose
python3 - "$WORK" "experiments/results/pose/rssi$SUFFIX.csv" <<'PY'
import csv, statistics, sys
work, dest = sys.argv[1], sys.argv[2]
rows = []
for sigma in ["0", "0.25", "0.5", "1"]:
    for attribution in ["naive", "pose-aware", "joint"]:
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

# The joint model's offsets against the truth: the true error of a measurement is the mean of
# its robot's errors over the dwell window it averaged.
import bisect, math
rows = []
for sigma in ["0.25", "0.5", "1"]:
    est_sq = prior_sq = 0.0
    cross = est_norm = true_norm = 0.0
    n = 0
    truth = {}
    for o in csv.DictReader(open(f"{work}/out-{sigma}-joint/offsets.csv")):
        path = f"{work}/s{sigma}/{o['trial']}/pose_errors.csv"
        key = (path, o["robot"])
        if key not in truth:
            ts, xs, ys = [], [], []
            for t in csv.DictReader(open(path)):
                if t["robot"] == o["robot"]:
                    ts.append(int(t["t_ms"]) / 1000.0)
                    xs.append(float(t["ex_m"]))
                    ys.append(float(t["ey_m"]))
            truth[key] = (ts, xs, ys)
        ts, xs, ys = truth[key]
        a = float(o["window_start_s"] or o["t_s"])
        b = float(o["window_end_s"] or o["t_s"])
        lo, hi = bisect.bisect_left(ts, a), bisect.bisect_right(ts, b)
        if hi <= lo:
            lo = min(bisect.bisect_left(ts, float(o["t_s"])), len(ts) - 1)
            hi = lo + 1
        tx = sum(xs[lo:hi]) / (hi - lo)
        ty = sum(ys[lo:hi]) / (hi - lo)
        ex, ey = float(o["ex_m"]), float(o["ey_m"])
        est_sq += (ex - tx) ** 2 + (ey - ty) ** 2
        prior_sq += tx * tx + ty * ty
        cross += ex * tx + ey * ty
        est_norm += ex * ex + ey * ey
        true_norm += tx * tx + ty * ty
        n += 1
    rows.append({"pose_sigma_m": sigma, "offsets": n,
                 "rms_error_m": round(math.sqrt(est_sq / (2 * n)), 4),
                 "rms_prior_m": round(math.sqrt(prior_sq / (2 * n)), 4),
                 "rms_estimate_m": round(math.sqrt(est_norm / (2 * n)), 4),
                 "correlation": round(cross / math.sqrt(est_norm * true_norm), 4)
                 if est_norm > 0 else ""})
with open(dest.replace("rssi", "offsets"), "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
    w.writeheader()
    w.writerows(rows)
for r in rows:
    print(r)
PY
