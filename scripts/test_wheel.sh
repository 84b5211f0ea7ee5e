#!/usr/bin/env bash
# Builds the abi3 release wheel with maturin, installs it with the test extras into a fresh
# virtual environment (no editable install, no source tree on the path) and runs pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/python -m pip install --quiet "maturin>=1.9.4,<2"
rm -rf target/wheels
.venv/bin/maturin build --release --quiet --interpreter .venv/bin/python
wheel=$(ls target/wheels/advantage_updating-*-abi3-*.whl)
echo "built $wheel"
# One temporary directory for the venv (torch makes it ~6 GB) and the test copy, removed
# on exit however the run ends.
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
venv=$tmp/venv
python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet "$wheel[test]"
# Run the tests from a copy, so that nothing but the installed wheel can be imported.
work=$tmp/work
mkdir "$work"
cp -r tests pyproject.toml README.md "$work/"
paths=(tests)
if compgen -G "notebooks/*.ipynb" >/dev/null; then cp -r notebooks "$work/"; paths+=(notebooks); fi
cd "$work"
"$venv/bin/python" -c "import advantage_updating, sys; print('testing', advantage_updating.__file__)"
"$venv/bin/python" -m pytest "${paths[@]}" --nbmake -p no:cacheprovider -q "$@"
