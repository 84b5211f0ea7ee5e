#!/usr/bin/env bash
# Every test, from a fresh clone: sets up .venv (Python dependencies and a release build of
# the extension, via scripts/setup.sh), then runs the linters, cargo test, and pytest over
# tests/ and the notebooks (nbmake).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh test
export PATH="$PWD/.venv/bin:$PATH"
# pyo3's build script must see the venv's interpreter for the `python` feature.
export PYO3_PYTHON="$PWD/.venv/bin/python"

echo "== lint"
cargo fmt --check
cargo clippy --quiet --all-targets --features python -- -D warnings
ruff check .
ruff format --check .

echo "== cargo test"
cargo test --quiet

echo "== pytest (tests and notebooks)"
paths=(tests)
compgen -G "notebooks/*.ipynb" >/dev/null && paths+=(notebooks)
pytest "${paths[@]}" --nbmake -p no:cacheprovider "$@"
