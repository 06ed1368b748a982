#!/usr/bin/env bash
# Every test: the Rust workspace's, then the Python package's (crates/python, pytest).
#
# The Python part builds the extension (maturin, the dev profile: optimised
# dependencies, as the tests' build) into a virtual environment under target/ (maturin,
# numpy and pytest from PyPI on first use) and runs crates/python/tests against the
# `nashformer` command cargo just built. Without python3 it
# says so and skips, except under CI (CI=true), where that is a failure.
set -euo pipefail
cd "$(dirname "$0")/.."

cargo test --workspace

under_ci() { [[ "$(echo "${CI:-}" | tr '[:upper:]' '[:lower:]')" =~ ^(true|1|yes)$ ]]; }
if ! command -v python3 > /dev/null || ! python3 -c 'import sys, venv, ensurepip; sys.exit(sys.version_info < (3, 9))' 2> /dev/null; then
    echo "SKIPPED: the Python package's tests need python3 >= 3.9 with venv and ensurepip (Debian: python3-venv)"
    if under_ci; then exit 1; fi
    exit 0
fi

venv="target/python-venv"
if [[ ! -x "$venv/bin/python" ]]; then
    python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check "maturin>=1.5,<2" numpy pytest
rm -rf target/wheels
"$venv/bin/maturin" build --quiet --profile dev -m crates/python/Cargo.toml --interpreter "$venv/bin/python" -o target/wheels
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --force-reinstall --no-deps target/wheels/nashformer-*.whl
NASHFORMER_BIN="$PWD/target/debug/nashformer" "$venv/bin/python" -m pytest -q crates/python/tests
