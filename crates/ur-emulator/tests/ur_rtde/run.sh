#!/usr/bin/env bash
# Third-party client check: ur_rtde (PyPI) against ur-emulator on its own loopback address.
# Creates a venv with ur-rtde, builds the emulator and the driver; each pass starts the emulator,
# runs one check against it and stops it: check.py as an e-Series and as a CB3, then
# foreign_script.py (a ur_rtde script left running by a killed client, then our driver).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../../../.." && pwd)"
host="${UR_RTDE_HOST:-127.0.0.2}"
venv="${UR_RTDE_VENV:-${TMPDIR:-/tmp}/ur-rtde-venv}"

if ! "$venv/bin/python" -c "import rtde_control, rtde_receive" 2>/dev/null; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet --disable-pip-version-check "ur-rtde==1.6.5"
fi

cargo build --quiet --release --manifest-path "$root/Cargo.toml" -p ur-tools --bin ur-emulator \
    -p experiments --bin experiments
# run_pass ADDR VERSION SCRIPT ARGS...: the emulator on ADDR claiming VERSION, then the venv's
# Python on SCRIPT ARGS, with the emulated cell's files in the folder $EMULATOR_CELL.
run_pass() {
    local addr="$1" version="$2" script="$3"
    shift 3
    local log cell
    log="$(mktemp)"
    cell="$(mktemp -d)"
    "$root/target/release/ur-emulator" --bind "$addr" --version "$version" --run-for-s 300 \
        --write-cell "$cell" >"$log" 2>&1 &
    local emulator=$!
    for _ in $(seq 1 100); do
        if grep -q "ur-emulator ready" "$log"; then break; fi
        if ! kill -0 "$emulator" 2>/dev/null; then break; fi
        sleep 0.1
    done
    local status=0
    if grep -q "ur-emulator ready" "$log"; then
        echo "== $script against ur-emulator $version on $addr"
        EMULATOR_CELL="$cell" timeout 120 "$venv/bin/python" "$here/$script" "$@" || status=$?
    else
        status=1
    fi
    kill "$emulator" 2>/dev/null || true
    wait "$emulator" 2>/dev/null || true
    if [ "$status" -ne 0 ]; then
        echo "== emulator log"
        cat "$log"
    fi
    rm -rf "$log" "$cell"
    return "$status"
}

# As an e-Series (5.11, 500 Hz) on $host, as a CB3 (3.15, 125 Hz) on the next loopback address.
run_pass "$host" 5.11.0.0 check.py "$host" e-series
cb3="${UR_RTDE_HOST_CB3:-127.0.0.3}"
run_pass "$cb3" 3.15.7.0 check.py "$cb3" cb3
# A ur_rtde script left running by a client killed with SIGKILL, then our driver: it must never
# command the foreign script (docs/results/robot-faults.md, "Program identity").
foreign="${UR_RTDE_HOST_FOREIGN:-127.0.0.4}"
run_pass "$foreign" 5.11.0.0 foreign_script.py "$foreign" "$root/target/release/experiments" \
    "$root/crates/experiments/tests/fixtures/pomdp-expert"
