#!/usr/bin/env bash
# Makes a swarm's TLS certificates for zenoh between rovers: one CA and one certificate + key
# per rover (CN member-<id>), with swarmrank-certs (rcgen; built here when missing).
#
# Usage: scripts/make-swarm-certs.sh DIR SIZE [--host ID=ADDR]... [--days N] [--ca-days N]
#                                    [--expired ID]... [--bin PATH]
#
#   DIR           where the files go: DIR/ca.pem, DIR/ca.key (mode 0600), and per rover
#                 DIR/member-<id>.pem + DIR/member-<id>.key (mode 0600), ids 0..SIZE-1,
#                 DIR/member-<id>.sign (its own Ed25519 signing key, mode 0600) and
#                 DIR/signers.toml (every member's public key, for every rover)
#   --host ID=ADDR  an address (IP or DNS name) the other rovers dial rover ID at; connecting
#                 rovers check it (server-name check), so give every rover's; repeatable
#   --days N      rover certificates valid for N days (default 30); reissue before they run out
#   --ca-days N   the CA valid for N days (default 365)
#   --expired ID  make rover ID's certificate already expired (to see it refused); repeatable
#   --bin PATH    the swarmrank-certs binary (default target/release/swarmrank-certs, built
#                 with `cargo build --release -p swarmrank-protocol --features zenoh --bin
#                 swarmrank-certs` when missing)
#
# An existing DIR/ca.pem + DIR/ca.key is reused (more rovers, or new rover certificates for
# the same CA); delete them to start a new CA. Give each rover ca.pem, signers.toml, its own
# member-<id>.pem, member-<id>.key and member-<id>.sign, never ca.key, all in one folder: a
# rover signs by default with the .sign and signers.toml next to its certificate. Reissuing a
# member makes it a new signing key too: hand the new signers.toml to every rover.
#
# Revocation: zenoh 1.10's TLS link checks no revocation list (CRL) and no OCSP, so a
# certificate cannot be revoked. Keep rover certificates short-lived (--days), and for a lost
# or compromised rover make a new CA (delete DIR/ca.*, rerun, hand out the new files): the
# old certificates then fail at every rover.
set -euo pipefail
cd "$(dirname "$0")/.."

usage() { sed -n '2,30p' "$0" >&2; exit 2; }
[ $# -ge 2 ] || usage
dir=$1 size=$2
shift 2
[[ "$size" =~ ^[0-9]+$ ]] && [ "$size" -ge 1 ] && [ "$size" -le 64 ] ||
    { echo "SIZE must be 1-64 rovers, not '$size'" >&2; exit 2; }
days=30 ca_days=365 bin=target/release/swarmrank-certs
expired=() hosts=()
while [ $# -gt 0 ]; do
    case $1 in
        --host) hosts+=("$2"); shift 2 ;;
        --days) days=$2; shift 2 ;;
        --ca-days) ca_days=$2; shift 2 ;;
        --expired) expired+=("$2"); shift 2 ;;
        --bin) bin=$2; shift 2 ;;
        *) usage ;;
    esac
done

if [ ! -x "$bin" ]; then
    echo "building swarmrank-certs ..." >&2
    cargo build --release -p swarmrank-protocol --features zenoh --bin swarmrank-certs >&2
fi

if [ -f "$dir/ca.pem" ] && [ -f "$dir/ca.key" ]; then
    echo "reusing the CA in $dir" >&2
else
    "$bin" ca --out "$dir" --days "$ca_days" >/dev/null
fi
for ((id = 0; id < size; id++)); do
    validity=(--days "$days")
    for e in "${expired[@]+"${expired[@]}"}"; do
        [ "$e" = "$id" ] && validity=(--expired)
    done
    names=()
    for h in "${hosts[@]+"${hosts[@]}"}"; do
        [ "${h%%=*}" = "$id" ] && names+=(--host "${h#*=}")
    done
    # Each member also gets its signing key, and signers.toml is rewritten with its public key.
    "$bin" member --ca "$dir" --member "$id" "${names[@]+"${names[@]}"}" "${validity[@]}" >/dev/null
done
echo "$dir: ca.pem, ca.key, member-0..$((size - 1)) (.pem, .key, .sign) and signers.toml"
