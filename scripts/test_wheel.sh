#!/usr/bin/env bash
# The README's "Build and install a wheel" commands, as written, in a fresh clone of this
# checkout's HEAD (a new user's shell: no virtual environment active); then the test extras
# into the wheel's environment and pytest over a copy of tests/, so that nothing but the
# installed wheel can be imported. The notebooks and the CI-only README example (PPO) ran
# in scripts/test.sh already and exercise no code the tests do not: they are not run twice.
# Nor are the tests of pure-Python layers whose code is the same file in the wheel and in
# the checkout, which scripts/test.sh ran against the same compiled core: the deep learners
# and TimeStep (torch; test_sb3, test_dau, test_dau_saturation, test_deep_protocol,
# test_hardening_dau, test_hardening_timestep and the port of SB3's suites over DAU,
# test_peer_conventions_dau), the experiments, the mean field and the reproduction
# (test_experiments, test_meanfield, test_reproduce, test_lq_experiment,
# test_qlearning_protocol), the plots (test_plotting), the documentation's code blocks
# (test_docs) and the NumPy benchmark's check (test_bench_lq). What runs here is every test
# of the compiled core and of what the wheel itself must get right: its stubs (stubtest), the
# README's wheel commands, the environments, learners, threads, hardening, fuzzing and Ctrl-C,
# on every core except the tests that time a signal's handling, which run alone afterwards.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
# One temporary directory for the clone, its venvs (torch makes them ~6 GB) and the test
# copy, removed on exit however the run ends.
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
git clone --quiet "$root" "$tmp/clone"
block=$(python3 - "$root/README.md" <<'PY'
import re, sys
text = open(sys.argv[1]).read()
found = [b for b in re.findall(r"^```bash\n(.*?)^```$", text, flags=re.M | re.S) if "maturin build" in b]
assert len(found) == 1, f"expected one bash block with 'maturin build' in the README, found {len(found)}"
print(found[0])
PY
)
echo "== the README's wheel commands, in a fresh clone:"
echo "$block"
(
  cd "$tmp/clone"
  unset VIRTUAL_ENV PYTHONPATH
  bash -euo pipefail -c "$block"
)
wheel=$(ls "$tmp"/clone/dist/advantage_updating-*-abi3-*.whl)
venv=$tmp/clone/wheel-venv
echo "built and installed $wheel"
"$venv/bin/python" -m pip install --quiet "$wheel[test]"
work=$tmp/work
mkdir "$work"
cp -r tests pyproject.toml README.md "$work/"
cd "$work"
"$venv/bin/python" -c "import advantage_updating, sys; print('testing', advantage_updating.__file__)"
skip=(test_sb3 test_dau test_dau_saturation test_deep_protocol test_hardening_dau
  test_hardening_timestep test_peer_conventions_dau test_experiments test_meanfield test_reproduce
  test_lq_experiment test_qlearning_protocol test_plotting test_docs test_bench_lq)
ignore=()
for t in "${skip[@]}"; do ignore+=(--ignore "tests/$t.py"); done
# As in scripts/test.sh: on every core, then the tests that time a signal's handling, alone.
CI= "$venv/bin/python" -m pytest tests "${ignore[@]}" -p no:cacheprovider -q \
  -n "${PYTEST_WORKERS:-auto}" -m "not serial" "$@" || [ $? -eq 5 ]
CI= "$venv/bin/python" -m pytest tests "${ignore[@]}" -p no:cacheprovider -q -m serial "$@" || [ $? -eq 5 ]  # 5: nothing selected
