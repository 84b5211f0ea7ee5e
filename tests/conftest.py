"""Shared test configuration: tests marked ``ci`` (slow ones, such as the README's
reproduction and training commands) run only in CI, i.e. when the environment variable
``CI`` is ``true`` (``.ci/run`` sets it)."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator

import pytest

IN_CI = os.environ.get("CI", "").lower() == "true"

# stable-baselines3 makes a fresh SB3-<time> folder under the temporary directory for every
# model's default logger unless SB3_LOGDIR names one: one shared folder, not hundreds.
os.environ.setdefault(
    "SB3_LOGDIR", os.path.join(tempfile.gettempdir(), "advantage-updating-sb3-logs")
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if IN_CI:
        return
    skip = pytest.mark.skip(reason="slow: runs only in CI (set CI=true to run it here)")
    for item in items:
        if "ci" in item.keywords:
            item.add_marker(skip)


@pytest.fixture
def torch_one_thread() -> Iterator[None]:
    """torch on one thread for the test: each test of the deep learners is small, and the
    tests run on every core already (pytest-xdist); torch's own threads would contend."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
