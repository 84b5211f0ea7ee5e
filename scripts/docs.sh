#!/usr/bin/env bash
# The documentation site: builds it with `mkdocs build --strict` into site/ (every
# cross-reference, link, anchor and API entry must resolve; a warning fails), then opens it
# in headless Chromium from a local server on 127.0.0.1 (scripts/docs_browser_check.py: the
# home page, the API entry of AdvantageUpdating, a notebook page, the search for "advantage";
# it fails on a JavaScript error, a missing figure, unrendered math or an empty search) and
# leaves screenshots in site-check/. Needs the docs extra (`bash scripts/setup.sh docs`;
# scripts/test.sh installs it) and Debian's chromium, which it installs when missing.
# Usage: bash scripts/docs.sh [--no-browser]
set -euo pipefail
cd "$(dirname "$0")/.."
py=${PYTHON:-.venv/bin/python}
say() { echo "docs: $*" >&2; }
start=$SECONDS
# The CLI page is generated from the parser and the API pages from the package: build the
# package in this checkout, whatever is installed.
export PYTHONPATH="$PWD/python${PYTHONPATH:+:$PYTHONPATH}"
export NO_MKDOCS_2_WARNING=1
"$py" -m mkdocs build --strict --quiet
say "built site/ with mkdocs build --strict in $((SECONDS - start)) s"
[ "${1:-}" = "--no-browser" ] && exit 0
if ! command -v chromium >/dev/null 2>&1; then
  say "installing Debian's chromium for the browser check"
  if [ "$(id -u)" = 0 ]; then sudo=(); else sudo=(sudo); fi
  "${sudo[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${sudo[@]}" apt-get install -y -qq chromium >/dev/null
fi
check=$SECONDS
"$py" scripts/docs_browser_check.py site site-check
say "browser check in $((SECONDS - check)) s; $((SECONDS - start)) s in all"
