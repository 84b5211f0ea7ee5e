"""Every command the README shows, run as written.

- Its first two commands (set up and reproduce; run every test) are what CI runs itself:
  checked here to be, verbatim, in ``.ci/run``.
- Its Python examples run here, statement by statement; a statement whose comment is a
  Python literal (``sol.k1, sol.k2, sol.k3  # (0.93537, 0.94874, 1.02709)``) must give that
  value, to the digits shown. (The stable-baselines3 example that trains PPO moved to the
  documentation site; ``tests/test_docs.py`` runs every page's blocks the same way.)
- "Build and install a wheel" is run as written, in a fresh clone, by
  ``scripts/test_wheel.sh`` (which ``.ci/run`` runs), and the tests of the compiled core
  and of what a wheel must get right then run against the wheel it installed.

The tests skip where the README is not beside them (``scripts/test_wheel.sh`` runs the
tests from a copy, against the installed wheel).
"""

from __future__ import annotations

import ast
import contextlib
import math
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"

pytestmark = pytest.mark.skipif(not README.exists(), reason="no README beside the tests")


def blocks(lang: str) -> list[str]:
    text = README.read_text()
    return re.findall(rf"^```{lang}\n(.*?)^```$", text, flags=re.MULTILINE | re.DOTALL)


def block_with(lang: str, needle: str) -> str:
    found = [b for b in blocks(lang) if needle in b]
    assert len(found) == 1, f"expected one {lang} block with {needle!r}, found {len(found)}"
    return found[0]


def close(value: Any, shown: Any) -> bool:
    """Whether ``value`` matches ``shown`` to the digits the README shows."""
    if isinstance(shown, (tuple, list)):  # a list: an array's rows (``.K  # [[0.93537]]``)
        value = list(value)
        return len(value) == len(shown) and all(map(close, value, shown))
    if isinstance(shown, float):
        digits = len(repr(shown).split(".")[-1]) if "." in repr(shown) else 0
        return math.isclose(float(value), shown, abs_tol=0.5 * 10.0**-digits + 1e-12)
    return value == shown


@contextlib.contextmanager
def one_torch_thread(code: str) -> Iterator[None]:
    """For a block that trains with stable-baselines3: one torch thread, as the tests of the
    deep learners use (on a loaded 2-core machine a second thread makes a small network ten
    times slower), given back afterwards. Other blocks run as they are."""
    if "advantage_updating.sb3" not in code and "stable_baselines3" not in code:
        yield
        return
    pytest.importorskip("stable_baselines3")
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def run_block(code: str) -> dict[str, Any]:
    """Runs ``code`` statement by statement; checks the literal comments; returns its
    namespace."""
    lines = code.splitlines()
    namespace: dict[str, Any] = {"__name__": "__readme__"}
    for stmt in ast.parse(code).body:
        end = lines[stmt.end_lineno - 1]  # type: ignore[operator]
        comment = end.split("#", 1)[1].strip() if "#" in end else ""
        shown: Any = None
        try:
            shown = ast.literal_eval(comment.split(":")[0]) if comment else None
        except (ValueError, SyntaxError):
            pass
        if isinstance(stmt, ast.Expr):
            value = eval(compile(ast.Expression(stmt.value), "README.md", "eval"), namespace)
            if shown is not None:
                assert close(value, shown), f"{ast.unparse(stmt)} gave {value!r}, README: {shown}"
        else:
            exec(compile(ast.Module([stmt], []), "README.md", "exec"), namespace)
    return namespace


def test_the_first_two_commands_are_what_ci_runs() -> None:
    if not (ROOT / ".ci" / "run").exists():
        pytest.skip("not a source checkout (the tests run from a copy, against the wheel)")
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    first = blocks("bash")[0]
    commands = [line.split("#")[0].strip() for line in first.splitlines() if line.strip()]
    assert len(commands) == 2
    for command in commands:
        assert command in ci, command


def test_the_quick_start_runs_as_written() -> None:
    ns = run_block(block_with("python", "au.LQRSolution(dt=0.03, gamma=0.9)"))
    assert ns["result"].learned


def test_every_python_block_runs_as_written() -> None:
    # The quick start above, the n-dimensional and the DAU examples: every block.
    for code in blocks("python"):
        with one_torch_thread(code):
            run_block(code)


def test_the_front_page_is_short() -> None:
    # A front page (issue 19): the manual is the site, docs/.
    assert len(README.read_text()) <= 12_000


def test_the_wheel_commands_are_what_test_wheel_runs() -> None:
    # scripts/test_wheel.sh (run by .ci/run) runs the README's wheel block as written in a
    # fresh clone, then the tests against that wheel: here, that it reads this block.
    block_with("bash", "maturin build")
    if not (ROOT / "scripts" / "test_wheel.sh").exists():
        pytest.skip("not a source checkout (the tests run from a copy, against the wheel)")
    script = (ROOT / "scripts" / "test_wheel.sh").read_text()
    assert '"maturin build" in b' in script and "git clone" in script
    assert "bash scripts/test_wheel.sh" in (ROOT / ".ci" / "run").read_text()
