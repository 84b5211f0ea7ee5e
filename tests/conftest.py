"""Shared test configuration: tests marked ``ci`` (slow ones, such as the README's
reproduction and training commands) run only in CI, i.e. when the environment variable
``CI`` is ``true`` (``.ci/run`` sets it)."""

from __future__ import annotations

import os

import pytest

IN_CI = os.environ.get("CI", "").lower() == "true"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if IN_CI:
        return
    skip = pytest.mark.skip(reason="slow: runs only in CI (set CI=true to run it here)")
    for item in items:
        if "ci" in item.keywords:
            item.add_marker(skip)
