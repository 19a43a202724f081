#!/usr/bin/env bash
# Runs the paper's sweep and the two variations the README discusses, and copies each
# summary.csv and figure3.png into experiments/results/<name>/ (what the README shows).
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
