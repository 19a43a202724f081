#!/usr/bin/env bash
# What the test command needs beyond a Rust toolchain: Debian's Chromium, for the live view's
# browser test (tests/tests/live_view.rs). Installed only where it is missing; needs root (or
# sudo) and apt. Without it the browser test says it was skipped — except under CI, where it
# fails, so CI always runs it.
set -euo pipefail
if command -v chromium >/dev/null 2>&1 || [ -x /usr/bin/chromium ]; then
  exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
  echo "install-test-deps: no apt-get here; install Chromium yourself to run the browser test" >&2
  exit 0
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  SUDO="sudo"
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends chromium
