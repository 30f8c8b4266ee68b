#!/usr/bin/env bash
# The README's test command: every test of the repository.
#  1. the Rust tests of the whole workspace (release);
#  2. the Python package (src/python): a virtual environment under
#     target/pyvenv with maturin, numpy, pytest, mujoco and matplotlib from
#     PyPI (src/python/requirements-test.txt), the abi3 wheel built in release
#     into target/wheels (same target dir as cargo, so the Rust crates build
#     once), installed, then pytest (src/python/tests) and the example script.
# Any failure fails the script, pytest's "no tests collected" (exit 5) included.
# PYTHON picks the interpreter (default python3, >= 3.9).
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
VENV="$PWD/target/pyvenv"

cargo test --release --workspace --locked

"$PYTHON" -c 'import sys; assert sys.version_info >= (3, 9), "Python >= 3.9 needed, found " + sys.version' 
if [ ! -x "$VENV/bin/python" ]; then
    "$PYTHON" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r src/python/requirements-test.txt

rm -f target/wheels/wholearm-*.whl
started=$(date +%s)
"$VENV/bin/maturin" build --release --locked -m src/python/Cargo.toml -o target/wheels -i "$VENV/bin/python"
echo "wheel built in $(( $(date +%s) - started )) s"
wheels=("$PWD"/target/wheels/wholearm-*.whl)
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --force-reinstall --no-deps "${wheels[0]}"

# Run from target/ so that the installed wheel, not a source folder, is imported.
export WHOLEARM_BIN="$PWD/target/release/wholearm"
(cd target && "$VENV/bin/python" -m pytest -q ../src/python/tests)
(cd target && "$VENV/bin/python" ../examples/python_quickstart.py --out example-out)
