"""The hand-written stubs of the extension agree with the compiled module."""

import subprocess
import sys


def test_stubtest_finds_no_inconsistency() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "advantage_updating._core"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
