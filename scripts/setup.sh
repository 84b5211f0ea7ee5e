#!/usr/bin/env bash
# Creates .venv (if missing) and installs the package, built from source in release mode,
# with the extras given as arguments (default: none). Safe to rerun: it rebuilds the Rust
# extension incrementally and skips what is installed.
set -euo pipefail
cd "$(dirname "$0")/.."
extras="${1:-}"
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
  .venv/bin/python -m pip install --quiet --upgrade pip
fi
spec="."
[ -n "$extras" ] && spec=".[$extras]"
.venv/bin/python -m pip install --quiet --editable "$spec"
