#!/usr/bin/env bash
# Builds the rover binaries (swarmrank-agent, swarmrank-bridge) as static musl executables for
# the Leo Rover's computers, strips them and prints their sizes:
#
#   aarch64-unknown-linux-musl   Raspberry Pi 4 / 5 (any 64-bit OS)
#   x86_64-unknown-linux-musl    LattePanda (Linux)
#
# Usage: scripts/build-rover.sh [--target TRIPLE]... [--test] [--no-install] [--soft] [--zenoh]
#                               [--out DIR]
#
#   --target T    build only T (repeatable; default both)
#   --test        also run the hardware crate's tests for each built target: natively for
#                 x86_64-musl, under qemu-aarch64 user emulation for aarch64 (installs qemu-user)
#   --no-install  never call rustup target add or apt-get; use what is installed
#   --soft        exit 0 even when a target was skipped (the fail-soft mode of docs/hardware.md, for CI)
#   --out DIR     where the stripped binaries go (default out/rover/<target>/)
#   --zenoh       build the agent with the zenoh transport (rovers on separate computers:
#                 `agent.peers`); adds about 9 MB and ~1 000 s of CPU to the build
#
# What it installs when missing (as root, or with sudo): the rustup targets, and Debian's
# musl-tools (musl-gcc, for crates that compile C for x86_64-musl), gcc-aarch64-linux-gnu +
# libc6-dev-arm64-cross + binutils-aarch64-linux-gnu (linker and strip for aarch64), and
# qemu-user for --test. rustup needs the Rust distribution server; where only package
# registries are reachable `rustup target add` fails, and the script says so:
#
#   SKIPPED aarch64-unknown-linux-musl: <reason>
#
# and exits 1 (unless --soft). It never touches the normal test command (.ci/run,
# `cargo test --workspace`): it builds into target/<triple>/ only.
#
# Binaries: the agent (package swarmrank-protocol) is built without the embedded map images
# (`--no-default-features --features ipc`: the rover loads its map by name without the 5 MB
# of PGMs, or from a path); the bridge as is.
set -uo pipefail
cd "$(dirname "$0")/.."

targets=()
run_tests=0
install=1
soft=0
zenoh=0
out_root="out/rover"
while [ $# -gt 0 ]; do
    case "$1" in
        --target) targets+=("$2"); shift 2 ;;
        --test) run_tests=1; shift ;;
        --no-install) install=0; shift ;;
        --soft) soft=1; shift ;;
        --zenoh) zenoh=1; shift ;;
        --out) out_root="$2"; shift 2 ;;
        -h|--help) sed -n '2,33p' "$0"; exit 0 ;;
        *) echo "build-rover.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
done
[ ${#targets[@]} -eq 0 ] && targets=(aarch64-unknown-linux-musl x86_64-unknown-linux-musl)

log() { printf '== %s\n' "$*"; }
skipped=()
skip() { # target reason
    printf 'SKIPPED %s: %s\n' "$1" "$2"
    skipped+=("$1")
}

as_root() {
    if [ "$(id -u)" -eq 0 ]; then "$@"; elif command -v sudo >/dev/null; then sudo "$@"; else return 1; fi
}

apt_updated=0
apt_install() { # packages...
    [ "$install" -eq 1 ] || return 1
    command -v apt-get >/dev/null || return 1
    if [ "$apt_updated" -eq 0 ]; then
        as_root apt-get update -qq >/dev/null 2>&1 || true
        apt_updated=1
    fi
    as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "$@" >/dev/null 2>&1
}

have_target() { rustup target list --installed 2>/dev/null | grep -qx "$1"; }

ensure_target() { # target -> 0 if installed
    if have_target "$1"; then return 0; fi
    if [ "$install" -eq 0 ]; then
        skip "$1" "rustup target not installed (and --no-install given)"
        return 1
    fi
    log "rustup target add $1"
    local err
    if ! err=$(timeout 600 rustup target add "$1" 2>&1); then
        skip "$1" "rustup target add failed (the Rust distribution server is probably unreachable from this machine): $(printf '%s\n' "$err" | grep -a -m 1 -i 'error' || printf '%s\n' "$err" | tail -n 1)"
        return 1
    fi
    have_target "$1" || { skip "$1" "rustup target add reported success but the target is not listed"; return 1; }
}

# Per-target toolchain: sets LINKER / CC / STRIP for the target, installing packages if needed.
ensure_tools() { # target
    case "$1" in
        x86_64-unknown-linux-musl)
            if ! command -v musl-gcc >/dev/null; then
                log "apt-get install musl-tools"
                apt_install musl-tools || echo "note: musl-tools not installed; pure-Rust crates still link with rustc's self-contained musl CRT"
            fi
            command -v musl-gcc >/dev/null && export CC_x86_64_unknown_linux_musl=musl-gcc
            STRIP=strip
            ;;
        aarch64-unknown-linux-musl)
            if ! command -v aarch64-linux-gnu-gcc >/dev/null || [ ! -e /usr/aarch64-linux-gnu/lib/crti.o ]; then
                log "apt-get install gcc-aarch64-linux-gnu libc6-dev-arm64-cross binutils-aarch64-linux-gnu"
                apt_install gcc-aarch64-linux-gnu libc6-dev-arm64-cross binutils-aarch64-linux-gnu || true
            fi
            if ! command -v aarch64-linux-gnu-gcc >/dev/null; then
                skip "$1" "no aarch64 linker: apt-get install gcc-aarch64-linux-gnu libc6-dev-arm64-cross failed or was not allowed"
                return 1
            fi
            export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_MUSL_LINKER=aarch64-linux-gnu-gcc
            export CC_aarch64_unknown_linux_musl=aarch64-linux-gnu-gcc
            STRIP=aarch64-linux-gnu-strip
            command -v "$STRIP" >/dev/null || STRIP=""
            ;;
        *)
            skip "$1" "not a rover target this script knows"
            return 1
            ;;
    esac
}

# The rover binaries that exist in the workspace: "package|binary|cargo flags".
bins=()
[ -f protocol/src/bin/swarmrank-agent/main.rs ] &&
    if [ "$zenoh" -eq 1 ]; then
        bins+=("swarmrank-protocol|swarmrank-agent|--no-default-features --features ipc,zenoh")
    else
        bins+=("swarmrank-protocol|swarmrank-agent|--no-default-features --features ipc")
    fi
{ [ -f hardware/src/bin/swarmrank-bridge.rs ] || [ -f hardware/src/bin/swarmrank-bridge/main.rs ]; } &&
    bins+=("swarmrank-hardware|swarmrank-bridge|")

summary=()
for t in "${targets[@]}"; do
    log "target $t"
    ensure_target "$t" || continue
    ensure_tools "$t" || continue
    out="$out_root/$t"
    mkdir -p "$out"
    ok=1
    for b in "${bins[@]}"; do
        IFS='|' read -r pkg bin flags <<<"$b"
        log "cargo build --release --target $t -p $pkg --bin $bin $flags"
        # shellcheck disable=SC2086
        if ! cargo build --release --locked --target "$t" -p "$pkg" --bin "$bin" $flags; then
            skip "$t" "cargo build of $bin failed (output above)"
            ok=0
            break
        fi
        cp "target/$t/release/$bin" "$out/$bin"
        if [ -n "${STRIP:-}" ]; then
            "$STRIP" "$out/$bin"
        else
            echo "note: no strip tool for $t; $bin left unstripped"
        fi
        kind=$(file -b "$out/$bin" 2>/dev/null | cut -d, -f1-2 || true)
        linkage=$(file -b "$out/$bin" 2>/dev/null | grep -o 'static[a-z -]*linked\|dynamically linked' | head -n 1)
        size=$(stat -c %s "$out/$bin")
        summary+=("$(printf '%-28s %-18s %9d bytes (%5.2f MB)  %s; %s' "$t" "$bin" "$size" "$(awk -v s="$size" 'BEGIN { print s / 1048576 }')" "${linkage:-?}" "$kind")")
        if [ "$size" -gt 10485760 ]; then
            echo "WARNING: $bin for $t is $size bytes, over the 10 MB rover budget"
        fi
    done
    [ "$ok" -eq 1 ] || continue
    if [ "$run_tests" -eq 1 ]; then
        runner_env=()
        excluded=()
        if [ "$t" = aarch64-unknown-linux-musl ]; then
            qemu=$(command -v qemu-aarch64-static || command -v qemu-aarch64 || true)
            if [ -z "$qemu" ]; then
                log "apt-get install qemu-user"
                apt_install qemu-user || apt_install qemu-user-static || true
                qemu=$(command -v qemu-aarch64-static || command -v qemu-aarch64 || true)
            fi
            if [ -z "$qemu" ]; then
                skip "$t (tests)" "no qemu-aarch64: apt-get install qemu-user failed"
                continue
            fi
            runner_env=(CARGO_TARGET_AARCH64_UNKNOWN_LINUX_MUSL_RUNNER="$qemu")
            log "hardware tests for $t under $qemu"
        else
            log "hardware tests for $t (native)"
        fi
        test_args=()
        if [ ${#runner_env[@]} -gt 0 ]; then
            # Under qemu-user a test that spawns one of our binaries fails with "Exec format
            # error" unless binfmt_misc hands aarch64 ELF files to qemu: run those test files
            # only where binfmt_misc has a qemu-aarch64 entry.
            if ls /proc/sys/fs/binfmt_misc/qemu-aarch64* >/dev/null 2>&1; then
                test_args=(--lib --bins --tests)
            else
                test_args=(--lib --bins)
                excluded=()
                for f in hardware/tests/*.rs; do
                    name=$(basename "$f" .rs)
                    if grep -q 'CARGO_BIN_EXE' "$f"; then excluded+=("$name"); else test_args+=(--test "$name"); fi
                done
                [ ${#excluded[@]} -gt 0 ] &&
                    echo "note: not run under qemu-user (they spawn the aarch64 binary as a child, which needs binfmt_misc): ${excluded[*]}"
            fi
        fi
        test_log=$(mktemp)
        if env "${runner_env[@]}" cargo test --release --locked --no-fail-fast --target "$t" -p swarmrank-hardware "${test_args[@]}" 2>&1 | tee "$test_log"; [ "${PIPESTATUS[0]}" -eq 0 ]; then
            summary+=("$(printf '%-28s hardware tests passed%s%s' "$t" "${runner_env:+ under qemu-user}" "${excluded:+ (not run: ${excluded[*]})}")")
        else
            failed=$(grep -a -E '^test .* FAILED$' "$test_log" | sed 's/^test \(.*\) \.\.\. FAILED$/\1/' | tr '\n' ' ')
            why="cargo test -p swarmrank-hardware failed for $t: ${failed:-see output above}"
            if [ ${#runner_env[@]} -gt 0 ] && grep -a -q 'Function not implemented' "$test_log"; then
                why="$why; 'Function not implemented' is qemu-user lacking a syscall or ioctl (qemu-user 7.2 has no TCSETS2, which serialport uses when it opens a port by path), not a fault of the binary"
            fi
            skip "$t (tests)" "$why"
        fi
        rm -f "$test_log"
    fi
done

echo
log "rover builds"
for line in "${summary[@]}"; do echo "$line"; done
if [ ${#skipped[@]} -gt 0 ]; then
    echo "not built or not tested: ${skipped[*]}"
    [ "$soft" -eq 1 ] && exit 0
    exit 1
fi
exit 0
