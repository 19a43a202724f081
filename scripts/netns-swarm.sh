#!/usr/bin/env bash
# Bring up by hand the N-rover swarm of hardware/tests/rover_netns.rs: a hub namespace with a
# Linux bridge, one network namespace per emulated rover joined to it by a veth pair (address
# 10.77.0.<k+1>/24, only inside the rover's namespace), per rover `swarmrank-bridge emulate`
# (mock rosbridge on the namespace's loopback, fake XBee on a pty) and `swarmrank-bridge run`
# (which starts its agent) inside the namespace, and per link (rover i connecting to rover
# j < i) a `swarmrank-bridge shape` relay inside rover j's namespace; zenoh listens on each
# namespace's loopback, so every byte between rovers crosses the bridge and a relay.
# The rovers talk zenoh TLS and sign what they originate: `up` makes a swarm CA, a
# certificate per rover (for its address), its signing key and signers.toml with
# scripts/make-swarm-certs.sh in $WORK/certs, and a swarm key (0600); the peers files name
# no [signing] table (signing is on by default, with the files next to the certificate).
# INSECURE=1 runs plain tcp instead (`insecure = true`: every bridge warns, trials record it;
# still signed, the keys named in [signing]); SIGNING=0 turns signing off
# (`[signing] enabled = false`: warned and recorded the same way).
#
# Usage (as root):
#   scripts/netns-swarm.sh up [N]      start N rovers (default 4)
#   scripts/netns-swarm.sh status      namespaces, processes, measurements so far
#   scripts/netns-swarm.sh cut K       link of rover K down in the kernel (a silent black hole)
#   scripts/netns-swarm.sh restore K   and up again
#   scripts/netns-swarm.sh down        stop every process (SIGTERM, bridges print summaries),
#                                      delete the namespaces and the shared-memory files
# Environment: BIN_DIR (target/release), WORK (/tmp/netns-swarm), NAME (srnet: the
#   namespaces' prefix and the swarm name), DELAY_MS (20), JITTER_MS (10), LOSS (0.02),
#   SPEED (2.0 m/s), INSECURE (0), SIGNING (1). Where `tc qdisc … netem` works, it shapes the veths instead
#   of the relays.
# Build first: cargo build --release -p swarmrank-hardware --bins &&
#   cargo build --release -p swarmrank-protocol --bins --features zenoh
set -euo pipefail

BIN_DIR=$(realpath "${BIN_DIR:-target/release}")
WORK=${WORK:-/tmp/netns-swarm}
NAME=${NAME:-srnet}
DELAY_MS=${DELAY_MS:-20}
JITTER_MS=${JITTER_MS:-10}
LOSS=${LOSS:-0.02}
SPEED=${SPEED:-2.0}
INSECURE=${INSECURE:-0}
SIGNING=${SIGNING:-1}
BRIDGE="$BIN_DIR/swarmrank-bridge"
AGENT="$BIN_DIR/swarmrank-agent"
ZENOH_PORT=7447

die() { echo "netns-swarm: $*" >&2; exit 1; }
ns() { echo "$NAME-r$1"; }
addr() { echo "10.77.0.$(($1 + 1))"; }
relay_port() { echo $((9000 + 10 * $1 + $2)); }
# Starts a command in the background, its output in $1.log, its pid in $1.pid.
start() {
  local tag=$1; shift
  "$@" >"$WORK/$tag.out" 2>"$WORK/$tag.log" &
  echo $! >"$WORK/$tag.pid"
}

up() {
  local n=${1:-4}
  [[ $(id -u) == 0 ]] || die "needs root (network namespaces)"
  command -v ip >/dev/null || die "needs iproute2 (ip)"
  for b in "$BRIDGE" "$AGENT"; do [[ -x $b ]] || die "missing $b (build it first)"; done
  [[ -x $BIN_DIR/swarmrank-certs ]] ||
    die "missing $BIN_DIR/swarmrank-certs (cargo build --release -p swarmrank-protocol --bins --features zenoh)"
  "$AGENT" --capabilities | grep -q zenoh || die "$AGENT lacks zenoh (--features zenoh)"
  [[ -e $WORK/rovers ]] && die "already up (run down first): $WORK"
  mkdir -p "$WORK"
  echo "$n" >"$WORK/rovers"
  local hub="$NAME-hub"
  ip netns add "$hub"
  ip -n "$hub" link add br0 type bridge
  ip -n "$hub" link set br0 up
  local netem=0
  for ((k = 0; k < n; k++)); do
    ip netns add "$(ns $k)"
    ip -n "$hub" link add "r$k" type veth peer name eth0 netns "$(ns $k)"
    ip -n "$hub" link set "r$k" master br0 up
    ip -n "$(ns $k)" addr add "$(addr $k)/24" dev eth0
    ip -n "$(ns $k)" link set eth0 up
    ip -n "$(ns $k)" link set lo up
    if ip netns exec "$(ns $k)" tc qdisc add dev eth0 root netem delay "${DELAY_MS}ms" \
      "${JITTER_MS}ms" loss "$(awk "BEGIN{print $LOSS*100}")%" 2>/dev/null; then
      netem=1
    fi
  done
  local shape=(--delay-ms "$DELAY_MS" --jitter-ms "$JITTER_MS" --loss "$LOSS")
  if ((netem)); then
    echo "link shaping: kernel netem on every rover's eth0"
    shape=()
  else
    echo "link shaping: user-space relays (no netem qdisc in this kernel)"
  fi
  (umask 077 && od -An -tx1 -N32 /dev/urandom | tr -d ' \n' >"$WORK/swarm.key")
  local scheme=tls hosts=()
  [[ $INSECURE == 1 ]] && scheme=tcp
  for ((k = 0; k < n; k++)); do hosts+=(--host "$k=$(addr $k)"); done
  "$(dirname "$0")/make-swarm-certs.sh" "$WORK/certs" "$n" "${hosts[@]}" \
    --bin "$BIN_DIR/swarmrank-certs"
  for ((i = 1; i < n; i++)); do
    for ((j = 0; j < i; j++)); do
      start "relay-$i-$j" ip netns exec "$(ns $j)" "$BRIDGE" shape \
        --listen "$(addr $j):$(relay_port $i $j)" --to "127.0.0.1:$((ZENOH_PORT + j))" \
        --link $((i * n + j)) "${shape[@]}"
    done
  done
  for ((k = 0; k < n; k++)); do
    local dir="$WORK/r$k"
    mkdir -p "$dir"
    start "emulate-$k" ip netns exec "$(ns $k)" "$BRIDGE" emulate \
      --config-out "$dir/emulated.toml" --speed-mps "$SPEED"
    for _ in $(seq 100); do [[ -s $dir/emulated.toml ]] && break; sleep 0.1; done
    [[ -s $dir/emulated.toml ]] || die "rover $k's emulator wrote no config: $WORK/emulate-$k.log"
    local port url connect=""
    port=$(sed -n 's/^port = "\(.*\)"$/\1/p' "$dir/emulated.toml" | head -1)
    url=$(sed -n 's/^url = "\(.*\)"$/\1/p' "$dir/emulated.toml" | head -1)
    for ((j = 0; j < k; j++)); do
      connect+="${connect:+, }\"$scheme/$(addr $j):$(relay_port $k $j)\""
    done
    cat >"$dir/peers.toml" <<TOML
key_prefix = "swarmrank/$NAME"
listen = ["$scheme/127.0.0.1:$((ZENOH_PORT + k))"]
connect = [$connect]
lease_ms = 2000
swarm_key_file = "$WORK/swarm.key"
TOML
    if [[ $scheme == tls ]]; then
      cat >>"$dir/peers.toml" <<TOML

[tls]
ca = "$WORK/certs/ca.pem"
cert = "$WORK/certs/member-$k.pem"
key = "$WORK/certs/member-$k.key"
TOML
    else
      echo "insecure = true" >>"$dir/peers.toml"
    fi
    if [[ $SIGNING == 0 ]]; then
      printf '\n[signing]\nenabled = false\n' >>"$dir/peers.toml"
    elif [[ $scheme == tcp ]]; then
      printf '\n[signing]\nkey = "%s"\npublic_keys = "%s"\n' \
        "$WORK/certs/member-$k.sign" "$WORK/certs/signers.toml" >>"$dir/peers.toml"
    fi
    cat >"$dir/bridge.toml" <<TOML
[serial]
port = "$port"
beacon = "0013A20040A1B2C3"

[rosbridge]
url = "$url"
pose_topic = "/merged_odom"
pose_type = "odometry"

[patrol]
map = "lobby"
robot = $k
strategy = "sebs"
speed_mps = $SPEED

[swarm]
name = "$NAME"
size = $n
seed = 7

[agent]
binary = "$AGENT"
state_dir = "$dir/state"
peers = "$dir/peers.toml"

[trial]
dir = "$WORK/trials"
TOML
    start "bridge-$k" ip netns exec "$(ns $k)" "$BRIDGE" run --config "$dir/bridge.toml"
  done
  echo "up: $n rovers in namespaces $NAME-r0..$NAME-r$((n - 1)), files in $WORK"
}

status() {
  ip netns list | grep "^$NAME-" || echo "no namespaces"
  for f in "$WORK"/*.pid; do
    [[ -e $f ]] || continue
    local pid tag
    pid=$(cat "$f"); tag=$(basename "$f" .pid)
    if kill -0 "$pid" 2>/dev/null; then echo "$tag: running ($pid)"; else echo "$tag: gone"; fi
  done
  for m in "$WORK"/trials/*/measurements.csv; do
    [[ -e $m ]] && echo "$m: $(($(wc -l <"$m") - 1)) measurements"
  done
}

down() {
  # Bridges first (each stops its agent and prints its summary), then emulators and relays.
  for kind in bridge emulate relay; do
    for f in "$WORK"/$kind-*.pid; do
      [[ -e $f ]] && kill -TERM "$(cat "$f")" 2>/dev/null || true
    done
    for f in "$WORK"/$kind-*.pid; do
      [[ -e $f ]] || continue
      local pid; pid=$(cat "$f")
      for _ in $(seq 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
      kill -KILL "$pid" 2>/dev/null || true
      rm -f "$f"
    done
  done
  for n in $(ip netns list | awk '{print $1}' | grep "^$NAME-" || true); do ip netns del "$n"; done
  rm -f /dev/shm/"sr_${NAME}_"* 2>/dev/null || true
  rm -f "$WORK/rovers"
  for o in "$WORK"/bridge-*.out; do [[ -s $o ]] && echo "$(basename "$o" .out): $(cat "$o")"; done
  echo "down: namespaces $NAME-* deleted; trials and logs stay in $WORK"
}

case ${1:-} in
  up) up "${2:-4}" ;;
  down) down ;;
  status) status ;;
  cut) ip -n "$(ns "${2:?rover}")" link set eth0 down ;;
  restore) ip -n "$(ns "${2:?rover}")" link set eth0 up ;;
  *) die "usage: $0 up [N] | status | cut K | restore K | down" ;;
esac
