"""Hostile input to the system family (``LinearQuadratic``, ``LQRSolution``), issue 24:
batch sizes that cannot be allocated, arguments that are not real numbers, floats in
messages, Ctrl-C during a long construction, and badly conditioned problems. Each gives an
ordinary exception naming the argument, or a correct result; never an abort, a silent
wrong answer or a swallowed KeyboardInterrupt."""

from __future__ import annotations

import datetime
import math
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
import scipy.linalg as sl

import advantage_updating as au
from advantage_updating import LinearQuadratic

ARGS = {"A": [[0.0, 1.0], [0.0, 0.0]], "B": [[1.0], [1.0]], "Q": np.eye(2), "R": 1.0}
SHAPES = {"A": (2, 2), "B": (2, 1), "Q": (2, 2), "R": (1, 1), "N": (2, 1)}


def raises(exc: type[Exception], match: str | None, call: Callable[[], Any]) -> Exception:
    with pytest.raises(exc, match=match) as info:
        call()
    assert isinstance(info.value, Exception)
    return info.value


def run_python(code: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


# -- sizes that cannot be allocated ----------------------------------------------------

BATCH_CALLS = """
import resource
import numpy as np
import advantage_updating as au

resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))
s = au.LinearQuadratic.preset("double_integrator")

def check(x, u):
    calls = {
        "policy": lambda: s.policy(x),
        "value": lambda: s.value(x),
        "step": lambda: s.step(x, u),
        "reward": lambda: s.reward(x, u),
        "advantage": lambda: s.advantage(x, u),
        "q_value": lambda: s.q_value(x, u),
    }
    for name, call in calls.items():
        if u is None and name not in ("policy", "value"):
            continue
        if u is not None and name in ("policy", "value"):
            continue
        try:
            call()
        except MemoryError as e:
            assert "needs more memory than can be allocated" in str(e), str(e)
            print(name, "MemoryError", flush=True)
        else:
            print(name, "no error", flush=True)
"""


def test_broadcast_batches_that_do_not_fit_raise_memory_error_not_abort() -> None:
    # Under a 4 GiB address-space limit: the case (10**10 rows, 160 GB), sizes
    # beyond the address space (2**80 rows), and valid sizes just too big (6e8 rows, a
    # 4.5 GiB result; the rows are read from the views, never copied), all from views that
    # cost nothing.
    code = (
        BATCH_CALLS
        + """
check(np.zeros((10**5, 1, 2)), np.zeros((10**5, 1)))
check(np.broadcast_to(0.0, (2**40, 1, 2)), np.broadcast_to(0.0, (2**40, 1)))
check(np.broadcast_to(0.0, (6 * 10**8, 2)), np.broadcast_to(0.0, (6 * 10**8, 1)))
check(np.broadcast_to(0.0, (2**45, 2)), None)
check(np.broadcast_to(0.0, (6 * 10**8, 2)), None)
print("done", flush=True)
"""
    )
    p = run_python(code)
    assert p.returncode == 0, (p.returncode, p.stdout, p.stderr)
    lines = p.stdout.splitlines()
    assert lines[-1] == "done"
    assert len(lines) == 17 and all("MemoryError" in line for line in lines[:-1]), p.stdout


def test_memory_error_names_the_result() -> None:
    # The result (10**10 values) is the one buffer: the rows of x and u are read from the
    # arguments as they are, never copied broadcast.
    code = (
        BATCH_CALLS
        + """
try:
    s.q_value(np.zeros((10**5, 1, 2)), np.zeros((10**5, 1)))
except MemoryError as e:
    print(e)
"""
    )
    p = run_python(code)
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith("the result, a float64 array of shape (100000, 100000), needs")


def test_batches_that_fit_are_unchanged() -> None:
    s = LinearQuadratic.preset("double_integrator")
    x, u = np.arange(6.0).reshape(3, 1, 2), np.arange(2.0).reshape(2, 1)
    q = s.q_value(x, u)
    assert q.shape == (3, 2)
    for i in range(3):
        for j in range(2):
            assert q[i, j] == s.q_value(x[i, 0], u[j])
    assert s.value(np.zeros((0, 2))).shape == (0,)
    nxt, r = s.step(np.zeros((0, 3, 2)), np.zeros((1, 1)))
    assert nxt.shape == (0, 3, 2) and r.shape == (0, 3)


# -- what is not a real number ---------------------------------------------------------


def not_real(shape: tuple[int, ...]) -> dict[str, Any]:
    ones = np.ones(shape)
    return {
        "bool": True,
        "bool array": ones.astype(bool),
        "complex": 1j,
        "complex array": ones + 1j,
        "string": "1",
        "string array": ones.astype(str),
        "bytes": b"1",
        "datetime array": np.full(shape, np.datetime64("2020-01-01")),
        "timedelta array": np.full(shape, np.timedelta64(1, "s")),
        "datetime object": datetime.timedelta(seconds=1),
        "object array": ones.astype(object),
        "masked array": np.ma.masked_array(ones, mask=np.zeros(shape, dtype=bool)),
        "nested list of bools": ones.astype(bool).tolist(),
        "nested list of complex": (ones + 0j).tolist(),
    }


@pytest.mark.parametrize("name", list(SHAPES))
@pytest.mark.parametrize("kind", list(not_real((1,))))
def test_matrix_arguments_refuse_what_is_not_real(name: str, kind: str) -> None:
    value = not_real(SHAPES[name])[kind]
    e = raises((TypeError, ValueError), None, lambda: LinearQuadratic(**{**ARGS, name: value}))
    assert str(e).startswith(f"{name} must"), str(e)


def batch_calls(s: LinearQuadratic) -> list[tuple[str, Callable[[Any], Any]]]:
    x, u = np.zeros(2), np.zeros(1)
    return [
        ("x", s.policy),
        ("x", s.value),
        ("x", lambda v: s.step(v, u)),
        ("u", lambda v: s.step(x, v)),
        ("x", lambda v: s.reward(v, u)),
        ("u", lambda v: s.reward(x, v)),
        ("x", lambda v: s.advantage(v, u)),
        ("u", lambda v: s.advantage(x, v)),
        ("x", lambda v: s.q_value(v, u)),
        ("u", lambda v: s.q_value(x, v)),
    ]


@pytest.mark.parametrize("kind", list(not_real((1,))))
def test_batch_arguments_refuse_what_is_not_real(kind: str) -> None:
    s = LinearQuadratic.preset("double_integrator")
    for name, call in batch_calls(s):
        width = 2 if name == "x" else 1
        value = not_real((width,))[kind]
        e = raises((TypeError, ValueError), None, lambda call=call, value=value: call(value))
        assert str(e).startswith(f"{name} must"), (name, kind, str(e))


def test_real_input_of_every_kind_is_accepted_and_equal() -> None:
    s = LinearQuadratic(**ARGS)
    valid = {"A": np.array(ARGS["A"]), "B": np.ones((2, 1)), "Q": 2 * np.eye(2)}
    valid.update({"R": np.ones((1, 1)), "N": np.array([[0.0], [1.0]])})
    for name, base in valid.items():
        ref = LinearQuadratic(**{**ARGS, name: base})
        for variant in (base.astype(np.int64), base.astype(np.float32), base.tolist()):
            assert LinearQuadratic(**{**ARGS, name: variant}) == ref, (name, variant)
    assert LinearQuadratic(**{**ARGS, "R": 1}) == LinearQuadratic(**{**ARGS, "R": [[1.0]]})
    x = np.array([1.0, -2.0])
    for xv in (x.astype(np.int8), x.astype(np.float16), x.astype(">f8"), [1, -2], (1.0, -2.0)):
        assert s.value(xv) == s.value(x)
        np.testing.assert_array_equal(s.policy(xv), s.policy(x))
        assert s.q_value(xv, np.array([3], dtype=np.int32)) == s.q_value(x, [3.0])


@pytest.mark.parametrize(
    ("kwargs", "exc", "name"),
    [
        ({"n_states": True, "n_actions": 1}, TypeError, "n_states"),
        ({"n_states": 2, "n_actions": np.bool_(True)}, TypeError, "n_actions"),
        ({"n_states": 2.0, "n_actions": 1}, TypeError, "n_states"),
        ({"n_states": 2, "n_actions": "1"}, TypeError, "n_actions"),
        ({"n_states": 2, "n_actions": 1, "seed": True}, TypeError, "seed"),
        ({"n_states": 2, "n_actions": 1, "seed": -1}, ValueError, "seed"),
        ({"n_states": 2, "n_actions": 1, "seed": 2**64}, ValueError, "seed"),
        ({"n_states": 2**70, "n_actions": 1}, ValueError, "n_states"),
        ({"n_states": -1, "n_actions": 1}, ValueError, "n_states"),
        ({"n_states": 2, "n_actions": 33}, ValueError, "n_actions"),
        ({"n_states": 2, "n_actions": 1, "dt": True}, TypeError, "dt"),
        ({"n_states": 2, "n_actions": 1, "gamma": 0.9j}, TypeError, "gamma"),
    ],
)
def test_preset_arguments_are_checked(kwargs: dict[str, Any], exc: type, name: str) -> None:
    e = raises(exc, None, lambda: LinearQuadratic.preset("random", **kwargs))
    assert str(e).startswith(name), str(e)


def test_preset_integers_of_numpy_types_are_accepted() -> None:
    a = LinearQuadratic.preset("random", n_states=np.int64(3), n_actions=np.uint8(2), seed=5)
    assert a == LinearQuadratic.preset("random", n_states=3, n_actions=2, seed=np.int32(5))


# -- messages ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "shown"),
    [
        (lambda: au.LQRSolution(dt=1e300, gamma=0.9), "got 1e300"),
        (lambda: au.LQRSolution(dt=-1e-300, gamma=0.9), "got -1e-300"),
        (lambda: au.LQRSolution(dt=0.1, gamma=1e300), "got 1e300"),
        (lambda: au.discount_integrals(1e300, 0.9), "got 1e300"),
        (lambda: LinearQuadratic(**ARGS, dt=1e300), "got 1e300"),
        (lambda: LinearQuadratic.preset("paper", gamma=-1e-310), "got -1e-310"),
        (lambda: LinearQuadratic([[1e200]], [[0.0]], 1.0, 1.0), "eigenvalue 1e200+0.0i"),
        (
            lambda: LinearQuadratic(
                [[1e-200, 0.0], [0.0, 0.0]], [[0.0], [1.0]], np.eye(2), 1.0, gamma=1.0
            ),
            "eigenvalue 1e-200+0.0i",
        ),
    ],
)
def test_floats_in_messages_are_compact(call: Callable[[], Any], shown: str) -> None:
    e = raises(ValueError, None, call)
    assert shown in str(e) and len(str(e)) < 500, str(e)
    assert not any(len(word) > 40 for word in str(e).split()), str(e)


# -- Ctrl-C ----------------------------------------------------------------------------


def default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.serial
@pytest.mark.parametrize(
    "construction",
    [
        'LinearQuadratic.preset("random", n_states=32, n_actions=32, seed=i)',
        "LinearQuadratic(a, b, np.eye(32), np.eye(32), dt=0.1)",
    ],
)
def test_ctrl_c_stops_a_loop_of_large_constructions(construction: str) -> None:
    # Three trials at different points of a construction (issue 24: 2 of 3 stopped in time).
    for delay in (0.3, 1.0, 1.7):
        ctrl_c_a_loop_of_constructions(construction, delay)


def ctrl_c_a_loop_of_constructions(construction: str, delay: float) -> None:
    code = f"""
import numpy as np
from advantage_updating import LinearQuadratic
rng = np.random.default_rng(0)
a, b = rng.normal(size=(32, 32)) / 6, rng.normal(size=(32, 32)) / 6
print("ready", flush=True)
i = 0
while True:
    {construction}
    i += 1
"""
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
        _, err = p.communicate(timeout=30)
        seconds = time.monotonic() - start
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    lines = err.strip().splitlines()
    assert lines and lines[-1].startswith("KeyboardInterrupt"), err
    assert p.returncode != 0
    assert seconds < 2.0, seconds


@pytest.mark.serial
@pytest.mark.parametrize(
    "construction",
    [
        'LinearQuadratic.preset("random", n_states=32, n_actions=32, seed=0)',
        "LinearQuadratic(a, b, np.eye(32), np.eye(32), dt=0.1)",
        'LinearQuadratic.preset("random", n_states=32, n_actions=1, seed=0)',
    ],
)
def test_a_signal_stops_one_large_construction_inside_it(construction: str) -> None:
    # A construction at n = 32 takes about half a second (more on a loaded machine): a
    # signal 50 ms in must stop it there, not when it returns.
    code = f"""
import signal, time
import numpy as np
from advantage_updating import LinearQuadratic
rng = np.random.default_rng(0)
a, b = rng.normal(size=(32, 32)) / 6, rng.normal(size=(32, 32)) / 6
def handler(signum, frame):
    raise KeyboardInterrupt
signal.signal(signal.SIGALRM, handler)
try:  # warm up
    {construction.replace("seed=0", "seed=1")}
except ValueError:
    pass
start = time.monotonic()
signal.setitimer(signal.ITIMER_REAL, 0.05)
try:
    {construction}
    print("completed", time.monotonic() - start)
except KeyboardInterrupt:
    print("interrupted", time.monotonic() - start)
except ValueError:
    print("refused", time.monotonic() - start)
"""
    p = run_python(code)
    assert p.returncode == 0, p.stderr
    what, seconds = p.stdout.split()
    assert what == "interrupted" and float(seconds) < 0.2, p.stdout


# -- badly conditioned problems ----------------------------------------------------------


def scipy_p(s: LinearQuadratic) -> np.ndarray:
    n, g = s.n_states, s.step_discount
    w = s.reward_matrix
    return sl.solve_discrete_are(
        math.sqrt(g) * s.Ad, math.sqrt(g) * s.Bd, w[:n, :n], w[n:, n:], s=w[:n, n:]
    )


def riccati_backward_error(s: LinearQuadratic, p: np.ndarray) -> float:
    """The discrete Riccati residual at P over the sum of its terms' norms."""
    n, g = s.n_states, s.step_discount
    w, ad, bd = s.reward_matrix, s.Ad, s.Bd
    wxx, wxu, wuu = w[:n, :n], w[:n, n:], w[n:, n:]
    lt = wxu.T + g * bd.T @ p @ ad
    sm = wuu + g * bd.T @ p @ bd
    terms = [wxx, -p, g * ad.T @ p @ ad, -lt.T @ np.linalg.solve(sm, lt)]
    res = sum(terms)
    return float(np.linalg.norm(res) / sum(np.linalg.norm(t) for t in terms))


@pytest.mark.parametrize("n", [20, 32])
def test_badly_conditioned_random_presets_are_solved_or_named(n: int) -> None:
    try:
        s = LinearQuadratic.preset("random", n_states=n, n_actions=1, dt=0.03)
    except ValueError as e:
        assert "too ill-conditioned" in str(e) and "try another dt;" not in str(e), str(e)
        assert "backward error of" in str(e)
        return
    p = scipy_p(s)
    # Ours is at least as accurate as scipy's, and the two agree to the conditioning.
    assert riccati_backward_error(s, s.P) <= max(riccati_backward_error(s, p), 1e-10)
    assert np.abs(s.P - p).max() / np.abs(p).max() < 0.05
    # The closed loop is stable: the discounted closed-loop spectral radius is below 1.
    g = s.step_discount
    rho = max(abs(np.linalg.eigvals(math.sqrt(g) * (s.Ad - s.Bd @ s.K))))
    assert rho < 1
