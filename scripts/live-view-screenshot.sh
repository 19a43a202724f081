#!/usr/bin/env bash
# Regenerates docs/live-view.png: the live view at 1400 × 900 in headless Chromium, at the end
# of a 300-step run with a kill and a restart, one node hovered. It is the browser test
# tests/tests/live_view_readable.rs (which checks that page) saving its screenshot; it needs
# chromium (scripts/install-test-deps.sh installs it).
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
command -v chromium >/dev/null 2>&1 || { echo "live-view-screenshot: chromium is not installed" >&2; exit 1; }
cd "$repo"
SWARMRANK_SCREENSHOT_DIR="$repo/docs" CI=1 nice -n 10 cargo test --release -p swarmrank-tests \
  --test live_view_readable -- a_finished_run_shows_ids_hover_cards --nocapture
echo "wrote docs/live-view.png"
