#!/usr/bin/env bash
# Creates .venv (if missing) and installs the package, built from source in release mode,
# with the extras given as arguments (default: none). Safe to rerun: it rebuilds the Rust
# extension incrementally and skips what is installed. It says what it is doing on stderr.
set -euo pipefail
cd "$(dirname "$0")/.."
extras="${1:-}"
say() { echo "setup: $*" >&2; }
if [ ! -x .venv/bin/python ]; then
  say "creating the virtual environment .venv"
  python3 -m venv .venv
  .venv/bin/python -m pip install --quiet --upgrade pip
fi
spec="."
[ -n "$extras" ] && spec=".[$extras]"
say "installing $spec into .venv: its Python dependencies, then the Rust extension, compiled"
say "in release mode (a few minutes the first time, seconds when little has changed)"
start=$SECONDS
.venv/bin/python -m pip install --quiet --editable "$spec"
say "done in $((SECONDS - start)) s: .venv/bin/python has advantage_updating"
