#!/usr/bin/env bash
# CI for the Python package (called by .ci/run): lints the PyO3 bindings, builds the
# finger_pomdp wheel into a fresh venv, and runs its pytest suite. Needs only Rust, gcc and
# a Python >= 3.10 with venv and pip; installs maturin, gymnasium, numpy, pytest and moviepy
# (for the RecordVideo test) itself.
# The SB3 smoke test is skipped here (torch from PyPI is several GB); docs/python.md says how
# to run it.
set -euo pipefail
cd "$(dirname "$0")"
crate=$(pwd)
root=$(cd ../.. && pwd)
python=${PYTHON:-python3}
venv="$root/target/finger-py-venv"
wheels="$root/target/finger-py-wheels"
start=$(date +%s)

echo "== finger-py: fresh venv ($($python --version))"
rm -rf "$venv" "$wheels"
"$python" -m venv "$venv"
"$venv/bin/pip" install --quiet --disable-pip-version-check "maturin>=1.9,<2" "gymnasium>=1.1" numpy pytest moviepy
export PYO3_PYTHON="$venv/bin/python"

echo "== finger-py: clippy with the Python bindings"
cargo clippy -p finger-py --features python --all-targets -- -D warnings

echo "== finger-py: wheel"
"$venv/bin/maturin" build --release --quiet -o "$wheels"
"$venv/bin/pip" install --quiet --disable-pip-version-check --no-deps "$wheels"/finger_pomdp-*.whl

echo "== finger-py: pytest"
# Run from outside the source tree, so that the installed wheel is what gets imported.
cd "$root/target"
"$venv/bin/python" -m pytest "$crate/tests" -q -rs -p no:cacheprovider --junitxml="$root/target/finger-py-pytest.xml"
# The core tests must have run, not been skipped: a missing golden file or fixture fails.
"$venv/bin/python" - "$root/target/finger-py-pytest.xml" <<'PY'
import sys
import xml.etree.ElementTree as ET

core = [
    "test_env_checker", "test_golden", "test_rust_equals_python", "test_bad_input", "test_vector", "test_filters",
    "test_render", "test_pomdp_file",
]
passed = {name: 0 for name in core}
for case in ET.parse(sys.argv[1]).iter("testcase"):
    module = case.get("classname", "").split(".")[-1]
    if module in passed and not list(case):
        passed[module] += 1
missing = [name for name, n in passed.items() if n == 0]
if missing:
    sys.exit(f"core test modules that ran no passing test: {missing}")
print("core test modules passed:", ", ".join(f"{k} ({v})" for k, v in passed.items()))
PY
echo "== finger-py: done in $(( $(date +%s) - start )) s"
