#!/usr/bin/env bash
# Runs the paper's sweep and the two variations docs/paper.md discusses, and copies each
# summary.csv and figure3.png into experiments/results/<name>/ (what docs/paper.md shows); then
# the communication-limits sweeps (experiments/comms-*.toml), whose runs.csv, summary.csv and
# comms-loss.png / comms-range.png go to experiments/results/comms/<loss|range|...>/; then the
# learned-model sweeps (auto-kappa*, robust, pose: summary.csv and their figures, the ladder's runs.csv);
# then the fusion-mode sweeps (fusion-modes, fusion-modes-learned, paper-gbp).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --bin swarmrank
for exp in paper paper-kappa equal-time; do
    extra=()
    # Four GBP variants per patrol already fill the figure; the exact solve is in summary.csv.
    [ "$exp" = paper-kappa ] && extra=(--no-exact)
    rm -rf "out/$exp"
    ./target/release/swarmrank sweep "experiments/$exp.toml" --out "out/$exp" "${extra[@]}" "$@"
    mkdir -p "experiments/results/$exp"
    cp "out/$exp/summary.csv" "out/$exp/figure3.png" "experiments/results/$exp/"
done
# Communication limits: message loss and range, scored at step 1000 and at step 300, and loss
# with anti-entropy off. The exact solve is left out of the figures (it sits on the GBP line at
# these κ); it is in summary.csv.
for exp in comms-loss comms-range comms-loss-300 comms-range-300 comms-loss-no-ae; do
    rm -rf "out/$exp"
    ./target/release/swarmrank sweep "experiments/$exp.toml" --out "out/$exp" --no-exact "$@"
    dest="experiments/results/comms/${exp#comms-}"
    mkdir -p "$dest"
    cp "out/$exp/runs.csv" "out/$exp/summary.csv" "out/$exp"/comms-*.png "$dest/"
done
# Learned κ and σ (the default) against fixed κ, at equal time and at consensus; the ladder of
# fixed κ on three maps gives the best fixed κ in hindsight. Robust factors under five sensor
# scenarios (scenarios.png); naive and pose-aware attribution under pose error (pose-error.png).
for exp in auto-kappa auto-kappa-consensus auto-kappa-ladder robust pose; do
    rm -rf "out/$exp"
    ./target/release/swarmrank sweep "experiments/$exp.toml" --out "out/$exp" --no-exact "$@"
    mkdir -p "experiments/results/$exp"
    cp "out/$exp/summary.csv" "out/$exp"/*.png "experiments/results/$exp/"
done
cp out/auto-kappa-ladder/runs.csv experiments/results/auto-kappa-ladder/
# Replica against GBP messages (issue 12), with the exact solve: runs.csv, summary.csv and
# fusion-modes.png (its comms-*.png put every condition in one tall grid and are not kept).
rm -rf out/fusion-modes
./target/release/swarmrank sweep experiments/fusion-modes.toml --out out/fusion-modes "$@"
mkdir -p experiments/results/fusion-modes
cp out/fusion-modes/runs.csv out/fusion-modes/summary.csv out/fusion-modes/fusion-modes.png \
    experiments/results/fusion-modes/
# The same grid with the learned model in both modes, and its rule (fusion-rule.csv: where mode
# gbp is at least as accurate as the replica; re-check with `swarmrank sweep --fusion-rule DIR`).
rm -rf out/fusion-modes-learned
./target/release/swarmrank sweep experiments/fusion-modes-learned.toml --out out/fusion-modes-learned "$@"
mkdir -p experiments/results/fusion-modes-learned
cp out/fusion-modes-learned/runs.csv out/fusion-modes-learned/summary.csv \
    out/fusion-modes-learned/fusion-modes.png out/fusion-modes-learned/fusion-rule.csv \
    experiments/results/fusion-modes-learned/
# The paper's Table 1 in both fusion modes side by side.
rm -rf out/paper-gbp
./target/release/swarmrank sweep experiments/paper-gbp.toml --out out/paper-gbp "$@"
mkdir -p experiments/results/paper-gbp
cp out/paper-gbp/summary.csv out/paper-gbp/figure3.png experiments/results/paper-gbp/
# Pose error on the RSSI field: synthetic trials replayed naive and pose-aware.
bash scripts/pose-rssi.sh 10 >/dev/null
