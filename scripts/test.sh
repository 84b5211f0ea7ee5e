#!/usr/bin/env bash
# Every test, from a fresh clone: sets up .venv (Python dependencies and a release build of
# the extension, via scripts/setup.sh, with the test and docs extras), then runs the linters,
# cargo test, pytest over tests/ and the notebooks (nbmake, on every core), and builds and checks the
# documentation site (scripts/docs.sh: mkdocs build --strict and headless Chromium).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh test,docs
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
# On every core (pytest-xdist), except the tests that assert how soon a signal is honoured
# (marked `serial`), which run alone afterwards so that a loaded machine cannot fail them.
pytest "${paths[@]}" --nbmake -p no:cacheprovider -n "${PYTEST_WORKERS:-auto}" -m "not serial" "$@" || [ $? -eq 5 ]
pytest tests -p no:cacheprovider -m serial "$@" || [ $? -eq 5 ]  # 5: nothing selected

echo "== docs (mkdocs build --strict, headless Chromium)"
bash scripts/docs.sh
