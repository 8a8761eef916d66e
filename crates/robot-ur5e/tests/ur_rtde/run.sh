#!/usr/bin/env bash
# Third-party client check: ur_rtde (PyPI) against ur-emulator on its own loopback address.
# Creates a venv with ur-rtde, builds and starts the emulator, runs check.py, stops the emulator.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../../../.." && pwd)"
host="${UR_RTDE_HOST:-127.0.0.2}"
venv="${UR_RTDE_VENV:-${TMPDIR:-/tmp}/ur-rtde-venv}"

if ! "$venv/bin/python" -c "import rtde_control, rtde_receive" 2>/dev/null; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet --disable-pip-version-check "ur-rtde==1.6.5"
fi

cargo build --quiet --release --manifest-path "$root/Cargo.toml" -p robot-ur5e --bin ur-emulator
# One pass as an e-Series (5.11, 500 Hz) on $host, one as a CB3 (3.15, 125 Hz) on the next
# loopback address.
run_pass() {
    local addr="$1" version="$2" flavour="$3"
    local log
    log="$(mktemp)"
    "$root/target/release/ur-emulator" --bind "$addr" --version "$version" --run-for-s 300 >"$log" 2>&1 &
    local emulator=$!
    for _ in $(seq 1 100); do
        if grep -q "ur-emulator ready" "$log"; then break; fi
        if ! kill -0 "$emulator" 2>/dev/null; then break; fi
        sleep 0.1
    done
    local status=0
    if grep -q "ur-emulator ready" "$log"; then
        echo "== ur_rtde against ur-emulator $version on $addr"
        timeout 120 "$venv/bin/python" "$here/check.py" "$addr" "$flavour" || status=$?
    else
        status=1
    fi
    kill "$emulator" 2>/dev/null || true
    wait "$emulator" 2>/dev/null || true
    if [ "$status" -ne 0 ]; then
        echo "== emulator log"
        cat "$log"
    fi
    rm -f "$log"
    return "$status"
}

run_pass "$host" 5.11.0.0 e-series
run_pass "${UR_RTDE_HOST_CB3:-127.0.0.3}" 3.15.7.0 cb3
