"""Caller-sized allocations of the n-dimensional learners and environments under a 4 GiB
address-space limit (issue 24): a MemoryError naming the argument, never an abort. Each case
runs in a fresh interpreter with ``RLIMIT_AS`` set, as on a small machine or a container."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

PRELUDE = """
import pickle
import resource
import numpy as np
import advantage_updating as au

resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))
"""

# A learner of 10**5 systems of 32 x 32 holds 2 GB of weights; one more copy does not fit.
BIG_LEARNER = """
s = au.LinearQuadratic.preset("random", n_states=32, n_actions=32)
learners = au.AdvantageUpdating(10**5, system=s)
"""

CASES = {
    "advantage_matrices": (BIG_LEARNER + "learners.advantage_matrices", "n_systems = 100000"),
    "__getstate__": (BIG_LEARNER + "learners.__getstate__()", "n_systems = 100000"),
    "pickle.dumps": (BIG_LEARNER + "pickle.dumps(learners)", "n_systems = 100000"),
    "LinearQuadraticVectorEnv": ("au.LinearQuadraticVectorEnv(2 * 10**7)", "num_envs = 20000000"),
    # A state's bytes are copied before they are checked: 2.3 GB, and a copy, do not fit.
    "__setstate__": (
        "au.AdvantageUpdating(2).__setstate__((bytes(2_300_000_000), b'', b'', 0, ''))",
        "state = 2300000000",
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_large_requests_raise_memory_error_not_abort(case: str) -> None:
    body, named = CASES[case]
    code = (
        PRELUDE
        + "try:\n"
        + textwrap.indent(textwrap.dedent(body).strip(), "    ")
        + "\nexcept MemoryError as e:\n    print('MemoryError', e)\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, (p.returncode, p.stderr[-2000:])
    assert p.stdout.startswith("MemoryError"), (p.stdout, p.stderr[-2000:])
    assert named in p.stdout and "needs more memory than can be allocated" in p.stdout, p.stdout
