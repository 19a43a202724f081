#!/usr/bin/env bash
# What the test command needs beyond a Rust toolchain, each installed only where it is missing:
# - Debian's Chromium, for the live view's browser test (tests/tests/live_view.rs); needs root
#   (or sudo) and apt.
# - A Python venv with the ROS client test's packages (tests/tests/ros_client.rs): roslibpy (a
#   rosbridge client), rosbags (ROS 2 message definitions) and websockets (the test's relay),
#   at pinned versions, in $SWARMRANK_TEST_DEPS/venv (default ~/.cache/swarmrank/test-deps);
#   needs python3 with venv and pip, and PyPI. The same venv has the official MCAP reader
#   (`mcap`), for the recording's metadata test (tests/tests/recording_metadata.rs).
# - The official npm Foxglove WebSocket client (@foxglove/ws-protocol, with ws for Node and
#   protobufjs to decode what it receives, as the Foxglove app does) at pinned versions, in
#   $SWARMRANK_TEST_DEPS/node, for tests/tests/foxglove_ws_protocol.rs; needs node and npm.
# Without one of them the test that needs it says it was skipped — except under CI, where it
# fails, so CI always runs it.
set -euo pipefail

install_chromium() {
  if command -v chromium >/dev/null 2>&1 || [ -x /usr/bin/chromium ]; then
    return 0
  fi
  if ! command -v apt-get >/dev/null 2>&1; then
    echo "install-test-deps: no apt-get here; install Chromium yourself to run the browser test" >&2
    return 0
  fi
  local sudo=""
  if [ "$(id -u)" -ne 0 ]; then
    sudo="sudo"
  fi
  export DEBIAN_FRONTEND=noninteractive
  $sudo apt-get update -q
  $sudo apt-get install -y -q --no-install-recommends chromium
}

# Pinned: the versions the ROS client test was written against.
PY_PACKAGES=(roslibpy==2.1.0 rosbags==0.11.9 websockets==17.4 mcap==1.6.0)

install_python() {
  local dir="${SWARMRANK_TEST_DEPS:-$HOME/.cache/swarmrank/test-deps}"
  local stamp="$dir/venv/.swarmrank-packages"
  if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "${PY_PACKAGES[*]}" ]; then
    return 0
  fi
  if ! command -v python3 >/dev/null 2>&1 || ! python3 -m venv --help >/dev/null 2>&1; then
    echo "install-test-deps: no python3 with venv here; the ROS client test needs it" >&2
    return 0
  fi
  mkdir -p "$dir"
  python3 -m venv "$dir/venv"
  if ! "$dir/venv/bin/python" -m pip --version >/dev/null 2>&1; then
    echo "install-test-deps: the venv has no pip; the ROS client test needs it" >&2
    return 0
  fi
  "$dir/venv/bin/python" -m pip install -q --disable-pip-version-check "${PY_PACKAGES[@]}"
  echo "${PY_PACKAGES[*]}" >"$stamp"
}

# Pinned: the versions the ws-protocol client test was written against.
NPM_PACKAGES=(@foxglove/ws-protocol@0.8.0 ws@8.23.4 protobufjs@7.6.6)

install_node() {
  local dir="${SWARMRANK_TEST_DEPS:-$HOME/.cache/swarmrank/test-deps}/node"
  local stamp="$dir/.swarmrank-packages"
  if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "${NPM_PACKAGES[*]}" ]; then
    return 0
  fi
  if ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; then
    echo "install-test-deps: no node and npm here; the ws-protocol client test needs them" >&2
    return 0
  fi
  mkdir -p "$dir"
  # A package.json of its own, so npm installs here and not into a parent project.
  [ -f "$dir/package.json" ] || echo '{"private": true}' >"$dir/package.json"
  npm install --prefix "$dir" --no-audit --no-fund --ignore-scripts --save-exact \
    --loglevel=error "${NPM_PACKAGES[@]}"
  echo "${NPM_PACKAGES[*]}" >"$stamp"
}

install_chromium
install_python
install_node
