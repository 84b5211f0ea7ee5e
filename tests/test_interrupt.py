"""Ctrl-C: a SIGINT sent to a process busy in a loop of calls into the extension (or in one
long ``learn``) must stop it promptly with a KeyboardInterrupt, never be swallowed by
argument conversion ("Exception ignored in: dtype(...)") or turned into another error."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

import pytest

# Every test here asserts how soon a signal is honoured: they run alone (scripts/test.sh).
pytestmark = pytest.mark.serial

SETUP = """
import numpy as np
import advantage_updating as au
"""

LOOPS = {
    # The reported case: float64 actions to a vector env, swallowed in most trials.
    "vector env step, float64 actions": """
        env = au.LQRVectorEnv(1, autoreset_mode="SameStep")
        env.reset(seed=0)
        a = np.zeros(1)
        READY
        while True:
            env.step(a)
    """,
    "vector env step, float32 actions": """
        env = au.LQRVectorEnv(4, autoreset_mode="SameStep")
        env.reset(seed=0)
        a = np.zeros((4, 1), dtype=np.float32)
        READY
        while True:
            env.step(a)
    """,
    "env step": """
        env = au.LQREnv()
        env.reset(seed=0)
        READY
        while True:
            if env.step(np.zeros(1))[3]:
                env.reset()
    """,
    "learner act and update": """
        learners = au.QLearning(3)
        x = [0.1, 0.2, 0.3]
        READY
        while True:
            u = learners.act(x, explore=True)
            learners.update(np.array(x), u, [0, 0, 0], x)
    """,
    "lqr_step and LQRSolution": """
        sol = au.LQRSolution(0.1, 0.9)
        READY
        while True:
            au.lqr_step([0.5, 0.1], np.float32(0.2), 0.1, 0.9)
            sol.advantage([0.5], [0.25])
            sol.value(np.arange(3))
    """,
    # Issue 24: the n-dimensional batch's float64 actions were tried as float32 first, and
    # the failed attempt's message (a dtype formatted) swallowed the interrupt.
    "n-dimensional vector env step, float64 actions": """
        env = au.LinearQuadraticVectorEnv(4, system="double_integrator")
        env.reset(seed=0)
        a = np.zeros((4, 1))
        READY
        while True:
            env.step(a)
    """,
    "one long learn": """
        learners = au.AdvantageUpdating(n_systems=100_000)
        READY
        learners.learn(10**9)
    """,
}


def default_sigint() -> None:
    """In the child, before exec: SIGINT back to its default, so that Python installs its
    KeyboardInterrupt handler as in a user's terminal. A shell without job control (a CI
    runner's background job, ``cmd &`` in a script) starts its children with SIGINT
    ignored, and Python then leaves it ignored."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def interrupt(
    body: str, delay: float = 0.3, timeout: float = 10.0
) -> tuple[float, float, int, str, str]:
    """Starts ``body`` in a fresh interpreter, sends SIGINT ``delay`` seconds after it is in
    its loop (where it prints READY), and returns (the signal's time, the exit's time, both
    of `time.monotonic`, which is the machine's clock; exit code, stdout, stderr)."""
    code = SETUP + textwrap.dedent(body).replace("READY", "print('ready', flush=True)")
    p = subprocess.Popen(
        [sys.executable, "-c", code],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,
    )
    try:
        assert p.stdout is not None and p.stdout.readline() == "ready\n"
        time.sleep(delay)
        start = time.monotonic()
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=timeout)
        return start, time.monotonic(), p.returncode, out, err
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()


def run_and_interrupt(body: str, delay: float = 0.3) -> tuple[float, int, str]:
    """:func:`interrupt`'s (seconds from the signal to the exit, exit code, stderr)."""
    start, end, code, _, err = interrupt(body, delay)
    return end - start, code, err


@pytest.mark.parametrize("case", list(LOOPS))
def test_ctrl_c_stops_a_loop_of_calls_promptly(case: str) -> None:
    trials = 3 if "float64" in case else 1
    for _ in range(trials):
        seconds, code, err = run_and_interrupt(LOOPS[case])
        lines = err.strip().splitlines()
        assert lines and lines[-1].startswith("KeyboardInterrupt"), err
        assert "Exception ignored" not in err, err
        assert code != 0
        assert seconds < 2.0, seconds


# Issue 24: n-dimensional `learn` chunked its work by a count of system-updates, so the work
# between two checks grew as (n + m)^3: 4.5 s at n = 8, m = 3; 25 s at n = 16, m = 8; 400 s
# at n = m = 32. The column kernel (n <= 4, m <= 2) is sized by time, the scalar loop checks
# within its steps; 5,000 systems at n = m = 32 make one time step (with tol) about 2 s.
LEARN_SIZES = [(4, 2, 100_000), (8, 3, 1000), (16, 8, 1000), (32, 32, 1), (32, 32, 5000)]


@pytest.mark.parametrize(("n", "m", "n_systems"), LEARN_SIZES)
@pytest.mark.parametrize("algorithm", ["AdvantageUpdating", "QLearning"])
def test_ctrl_c_stops_n_dimensional_learn_at_every_size(
    n: int, m: int, n_systems: int, algorithm: str
) -> None:
    # Small rates: no system diverges (which would end the run).
    rates = "alpha=1e-6" + (", beta=1e-6, omega=1e-6" if algorithm == "AdvantageUpdating" else "")
    body = f"""
        system = au.LinearQuadratic.preset("random", n_states={n}, n_actions={m}, dt=0.1)
        learners = au.{algorithm}({n_systems}, system=system, {rates})
        READY
        learners.learn(10**9, tol=1e-12)
    """
    for delay in (0.3, 1.1):
        seconds, code, err = run_and_interrupt(body, delay)
        lines = err.strip().splitlines()
        assert lines and lines[-1].startswith("KeyboardInterrupt"), err
        assert code != 0
        assert seconds < 2.0, (n, m, n_systems, delay, seconds)
