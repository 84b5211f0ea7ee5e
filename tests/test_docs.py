"""Every Python block on every page of the documentation site (``docs/**/*.md``), run as
written, and its commented values checked as ``tests/test_readme.py`` checks the README's:
a statement whose comment is a Python literal (``sol.k1, sol.k2, sol.k3  # (0.93537, ...)``)
must give that value, to the digits shown.

A block preceded by the line ``<!-- docs-test: ci -->`` trains a model for long (the PPO
example): it runs in CI only (``CI=true``), and its own check follows. The pages are the
site's sources; ``scripts/docs.sh`` builds and checks the site itself.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
CI_MARK = "<!-- docs-test: ci -->"

pytestmark = pytest.mark.skipif(not DOCS.is_dir(), reason="no docs/ beside the tests")


def _readme_tests() -> Any:
    spec = importlib.util.spec_from_file_location("_readme_tests", ROOT / "tests/test_readme.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def page_blocks() -> list[tuple[str, int, str, bool]]:
    """(page, block number, code, CI only) for every ```python block of every page."""
    out = []
    if not DOCS.is_dir():
        return out
    for page in sorted(DOCS.rglob("*.md")):
        if any(part.startswith("results") for part in page.relative_to(DOCS).parts):
            continue  # the reports the experiments write: tables, no code
        text = page.read_text()
        pattern = r"^(<!-- docs-test: ci -->\n)?```python\n(.*?)^```$"
        for i, m in enumerate(re.finditer(pattern, text, flags=re.MULTILINE | re.DOTALL)):
            out.append((str(page.relative_to(DOCS)), i, m.group(2), m.group(1) is not None))
    return out


BLOCKS = page_blocks()


def test_the_pages_have_code() -> None:
    # The pages hold the examples the README used to: a regex that stopped matching
    # must not pass by finding nothing.
    assert len(BLOCKS) >= 12, [b[:2] for b in BLOCKS]
    assert any(ci for *_, ci in BLOCKS)


@pytest.mark.parametrize(
    ("page", "index", "code", "ci_only"),
    [pytest.param(*b, id=f"{b[0]}#{b[1]}") for b in BLOCKS if not b[3]],
)
def test_block_runs_as_written(page: str, index: int, code: str, ci_only: bool) -> None:
    readme = _readme_tests()
    with readme.one_torch_thread(code):
        readme.run_block(code)


@pytest.mark.ci
def test_the_ppo_example_learns() -> None:
    pytest.importorskip("stable_baselines3")
    import torch

    found = [b for b in BLOCKS if b[3] and "PPO" in b[2]]
    assert len(found) == 1, [b[:2] for b in found]
    threads = torch.get_num_threads()  # the example sets it; give it back afterwards
    try:
        ns = _readme_tests().run_block(found[0][2])
    finally:
        torch.set_num_threads(threads)
    k1 = ns["venv"].env.solution.k1
    gain = -float(ns["u"][0, 0]) / 0.5
    assert abs(gain - k1) < 0.2, (gain, k1)


def test_every_ci_block_is_checked_here() -> None:
    # A block marked for CI runs only in a test of its own; each one has one.
    assert [b[0] for b in BLOCKS if b[3]] == ["environments.md"]


def test_the_cli_page_is_generated_from_the_parser() -> None:
    spec = importlib.util.spec_from_file_location("_cli_hook", DOCS / "hooks" / "cli.py")
    assert spec is not None and spec.loader is not None
    hook = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hook)
    text = hook.reference()
    for command in ("reproduce", "solve", "lq", "deep"):
        assert f"## `{command}`" in text
    for option in ("`--quick`", "`--full`", "`--maximizer`", "`--dt-min`", "`--gamma`"):
        assert option in text
    assert hook.MARKER in (DOCS / "cli.md").read_text()


def test_every_public_name_has_its_reference_entry() -> None:
    # Every (module, name) of the public API (tests/public_api.txt, which test_public_api.py
    # holds to the package) is documented: as itself, in its module's entry, or where it is
    # defined, or as the same object elsewhere (a re-export is documented once).
    import importlib

    api = "\n".join(p.read_text() for p in (DOCS / "api").glob("*.md"))
    entries = set(re.findall(r"^::: (\S+)$", api, flags=re.MULTILINE))
    listed = (ROOT / "tests" / "public_api.txt").read_text().splitlines()

    def resolve(path: str) -> object:
        try:
            return importlib.import_module(path)
        except ImportError:
            parent, _, attr = path.rpartition(".")
            return getattr(importlib.import_module(parent), attr)

    documented = {id(resolve(e)) for e in entries}
    missing = []
    for line in listed:
        if not line or line.startswith("#"):
            continue
        module, name = line.split()
        if name == "__version__":
            continue
        obj = getattr(importlib.import_module(module), name)
        places = {f"{module}.{name}", module}
        home = getattr(obj, "__module__", None)
        if isinstance(home, str):
            places |= {home, f"{home}.{getattr(obj, '__qualname__', name)}"}
        if not places & entries and id(obj) not in documented:
            missing.append(f"{module}.{name}")
    assert not missing, missing
