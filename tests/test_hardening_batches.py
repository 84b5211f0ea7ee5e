"""The batch methods of `LinearQuadratic` on views that cost nothing (issue 24): the
rows are read from the broadcast views, never copied whole, so memory is the result's (as
the 1-D classes need); a result that does not fit is a MemoryError at once, and a long
batch stops on Ctrl-C within 2 s, not after minutes."""

from __future__ import annotations

import numpy as np
import pytest
from test_interrupt import run_and_interrupt

import advantage_updating as au

# 10**8 rows: seconds of work (and an 0.8 GB result); a 1.6 GB copy of x before.
CALLS = {
    "policy": "s.policy(x)",
    "value": "s.value(x)",
    "step": "s.step(x, u)",
    "q_value": "s.q_value(x, u)",
}


@pytest.mark.serial
@pytest.mark.parametrize("call", list(CALLS))
def test_ctrl_c_stops_a_batch_of_broadcast_rows(call: str) -> None:
    body = f"""
        s = au.LinearQuadratic.preset("double_integrator", dt=0.1)
        x = np.broadcast_to(0.5, (10**8, 2))
        u = np.broadcast_to(0.1, (10**8, 1))
        READY
        {CALLS[call]}
        print("finished", flush=True)
    """
    seconds, code, err = run_and_interrupt(body, delay=0.3)
    lines = err.strip().splitlines()
    assert lines and lines[-1].startswith("KeyboardInterrupt"), err
    assert code != 0
    assert seconds < 2.0, seconds


def test_broadcast_rows_give_the_rows_of_the_copy() -> None:
    s = au.LinearQuadratic.preset("random", n_states=3, n_actions=2, dt=0.1)
    rng = np.random.default_rng(0)
    x, u = rng.normal(size=(4, 1, 3)), rng.normal(size=(5, 2))
    # Views (zero strides, a transposed copy) and their contiguous copies: the same bits.
    for xv, uv in [(np.broadcast_to(x, (4, 5, 3)), u), (x.transpose(1, 0, 2), u[:1])]:
        xc, uc = (
            np.ascontiguousarray(xv),
            np.ascontiguousarray(np.broadcast_to(uv, (*xv.shape[:-1], 2))),
        )
        for name in ("advantage", "q_value", "reward"):
            assert np.array_equal(getattr(s, name)(xv, uv), getattr(s, name)(xc, uc)), name
        nx, r = s.step(xv, uv)
        nxc, rc = s.step(xc, uc)
        assert np.array_equal(nx, nxc) and np.array_equal(r, rc)
        assert np.array_equal(s.policy(xv), s.policy(xc))
        assert np.array_equal(s.value(xv), s.value(xc))
