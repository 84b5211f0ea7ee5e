"""Hostile input, one test per class of defect: sizes that cannot be allocated, integers out
of range, values that are not real numbers, results that overflow, tiny dt, and objects
used from two threads at once. Each must give an ordinary exception (caught by ``except
Exception``) whose message names the argument, or a valid result; never an abort, a
pyo3 PanicException or a silent wrong answer.

Ctrl-C is tested in test_interrupt.py, random input in test_fuzz.py.
"""

from __future__ import annotations

import math
import pickle
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import advantage_updating as au


def raises(exc: type[Exception], match: str | None, call: Callable[[], Any]) -> Exception:
    with pytest.raises(exc, match=match) as info:
        call()
    # An ordinary exception, not pyo3's PanicException (a BaseException).
    assert isinstance(info.value, Exception)
    return info.value


def _overcommit_always() -> bool:
    p = Path("/proc/sys/vm/overcommit_memory")
    return p.exists() and p.read_text().strip() == "1"


# -- allocation ------------------------------------------------------------------------

# Allocations the kernel refuses without touching memory: more than the machine's memory
# (Linux's default heuristic overcommit refuses a single allocation beyond RAM + swap).
needs_refusing_kernel = pytest.mark.skipif(
    _overcommit_always(), reason="vm.overcommit_memory = 1 would grant the allocation"
)


@needs_refusing_kernel
@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: au.AdvantageUpdating(n_systems=2**31), "n_systems"),
        (lambda: au.QLearning(n_systems=2**32 - 1), "n_systems"),
        (lambda: au.LQRVectorEnv(num_envs=2**32 - 1), "num_envs"),
    ],
)
def test_sizes_that_do_not_fit_raise_memory_error(call: Callable[[], Any], name: str) -> None:
    raises(MemoryError, f"^{name} = \\d+ needs more memory than can be allocated", call)


def test_broadcast_results_that_do_not_fit_raise_memory_error() -> None:
    # Views of 2**40 elements cost nothing; their broadcast result would be 2**80 elements
    # (beyond the address space, refused on any kernel), or 2**45 (256 TiB, beyond a 47-bit
    # user address space), as numpy refuses np.add on the same views.
    row, col = np.broadcast_to(0.0, (1, 2**40)), np.broadcast_to(0.0, (2**40, 1))
    sol = au.LQRSolution(0.1, 0.9)
    for call in (
        lambda: au.lqr_step(col, row, 0.1, 0.9),
        lambda: sol.advantage(col, row),
        lambda: sol.q_value(col, row),
        lambda: sol.value(np.broadcast_to(0.0, (2**45,))),
        lambda: sol.policy(np.broadcast_to(0.0, (2**45,))),
    ):
        raises(MemoryError, "needs more memory than can be allocated", call)


# -- integers and sizes out of range ----------------------------------------------------

ENV = dict(dt=0.1)


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: au.LQRVectorEnv(num_envs=2**62), "num_envs"),
        (lambda: au.LQRVectorEnv(num_envs=10**12), "num_envs"),
        (lambda: au.LQRVectorEnv(num_envs=2**64), "num_envs"),
        (lambda: au.LQRVectorEnv(num_envs=0), "num_envs"),
        (lambda: au.LQRVectorEnv(2, max_episode_steps=2**64), "max_episode_steps"),
        (lambda: au.LQRVectorEnv(2, num_threads=2**64), "num_threads"),
        (lambda: au.LQRVectorEnv(2).reset(seed=2**64), "seed"),
        (lambda: au.LQRVectorEnv(2).reset(seed=[0, 2**70]), "seed"),
        (lambda: au.LQREnv().reset(seed=2**64), "seed"),
        (lambda: au.LQREnv().reset(seed=-1), "seed"),
        (lambda: au.AdvantageUpdating(n_systems=2**200), "n_systems"),
        (lambda: au.AdvantageUpdating(n_systems=2**32), "n_systems"),
        (lambda: au.QLearning(n_systems=-(2**130)), "n_systems"),
        (lambda: au.AdvantageUpdating(seed=2**64), "seed"),
        (lambda: au.QLearning(seed=2**300), "seed"),
        (lambda: au.AdvantageUpdating(normalizations_per_step=2**64), "normalizations_per_step"),
        (lambda: au.AdvantageUpdating(3).learn(2**64), "max_steps"),
        (lambda: au.QLearning(3).learn(2**200), "max_steps"),
        (lambda: au.QLearning(3).learn(-1), "max_steps"),
        (lambda: au.LQREnv(dt=10**400), "dt"),
        (lambda: au.LQRVectorEnv(2, episode_time=10**400), "episode_time"),
    ],
)
def test_integers_out_of_range_name_the_argument(call: Callable[[], Any], name: str) -> None:
    raises(ValueError, name, call)


# -- what is not a real number ----------------------------------------------------------

NOT_REAL = {
    "bool": True,
    "bool array": np.array([True, False]),
    "complex": 1 + 1j,
    "complex array": np.array([1 + 0j, 2 + 0j]),
    "datetime array": np.array(["2020-01-01", "2020-01-02"], dtype="datetime64[D]"),
    "string array": np.array(["0.5", "1.0"]),
    "object array": np.array([0.5, 1.0], dtype=object),
    "masked array": np.ma.masked_array([0.5, 1.0], mask=[False, True]),
}


def _array_arguments() -> list[tuple[str, Callable[[Any], Any]]]:
    sol = au.LQRSolution(0.1, 0.9)
    au2, q2 = au.AdvantageUpdating(2), au.QLearning(2)
    env = au.LQREnv(**ENV)
    env.reset(seed=0)
    vec = au.LQRVectorEnv(2, **ENV)
    vec.reset(seed=0)
    ok = np.array([0.1, 0.2])

    def set_w(learner: Any, name: str) -> Callable[[Any], Any]:
        return lambda v: setattr(learner, name, v)

    lq = au.LinearQuadratic.preset("double_integrator", dt=0.1)
    lq_au, lq_q = au.AdvantageUpdating(2, system=lq), au.QLearning(2, system=lq)
    xs, us = np.zeros((2, 2)), np.zeros((2, 1))

    return [
        ("x", lq_au.act),
        ("x", lambda v: lq_q.act(v, explore=True)),
        ("u", lambda v: lq_au.update(xs, v, ok, xs)),
        ("reward", lambda v: lq_q.update(xs, us, v, xs)),
        ("x_next", lambda v: lq_au.update(xs, us, ok, v)),
        ("u", lambda v: lq_au.normalize(xs, v)),
        ("x", lq_au.value),
        ("u", lambda v: lq_au.advantage(xs, v)),
        ("x", lq_au.advantage_ref),
        ("u", lambda v: lq_q.q_value(xs, v)),
        ("x", lq_q.max_q_value),
        ("advantage_matrices", set_w(lq_au, "advantage_matrices")),
        ("value_matrices", set_w(lq_au, "value_matrices")),
        ("q_matrices", set_w(lq_q, "q_matrices")),
        ("x", lambda v: au.lqr_step(v, 0.0, 0.1, 0.9)),
        ("u", lambda v: au.lqr_step(0.0, v, 0.1, 0.9)),
        ("x", sol.policy),
        ("x", sol.value),
        ("x", lambda v: sol.advantage(v, 0.0)),
        ("u", lambda v: sol.q_value(0.0, v)),
        ("x", au2.act),
        ("x", lambda v: q2.act(v, explore=True)),
        ("u", lambda v: au2.update(ok, v, ok, ok)),
        ("reward", lambda v: q2.update(ok, ok, v, ok)),
        ("x_next", lambda v: au2.update(ok, ok, ok, v)),
        ("u", lambda v: au2.normalize(ok, v)),
        ("x", au2.value),
        ("x", au2.advantage_ref),
        ("u", lambda v: q2.q_value(ok, v)),
        ("x", q2.max_q_value),
        ("w1", set_w(au2, "w1")),
        ("w4", set_w(q2, "w4")),
        ("action", lambda v: env.step(v if np.ndim(v) == 0 else v[:1])),
        ("actions", vec.step),
        ("x0", lambda v: vec.reset(options={"x0": v})),
    ]


@pytest.mark.parametrize("kind", list(NOT_REAL))
def test_what_is_not_a_real_number_is_refused_by_every_array_argument(kind: str) -> None:
    value = NOT_REAL[kind]
    for name, call in _array_arguments():
        if name == "action" and kind == "complex":
            continue  # a Python complex is not an action: also refused, by LQREnv itself
        e = raises(TypeError, None, lambda call=call: call(value))
        assert name in str(e), (name, kind, str(e))


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: au.AdvantageUpdating(n_systems=True), "n_systems"),
        (lambda: au.QLearning(seed=np.bool_(True)), "seed"),
        (lambda: au.AdvantageUpdating(dt=True), "dt"),
        (lambda: au.QLearning(alpha=np.complex128(0.5)), "alpha"),
        (lambda: au.LQRSolution(0.1, 0.9 + 0j), "gamma"),
        (lambda: au.discount_integrals(np.bool_(False), 0.9), "dt"),
        (lambda: au.AdvantageUpdating(3).learn(True), "max_steps"),
        (lambda: au.AdvantageUpdating(3).learn(10, tol=True), "tol"),
        (lambda: au.LQREnv(dt=True), "dt"),
        (lambda: au.LQRVectorEnv(num_envs=True), "num_envs"),
    ],
)
def test_bools_and_complex_numbers_are_not_scalars(call: Callable[[], Any], name: str) -> None:
    raises(TypeError, name, call)


def test_real_arrays_of_every_real_dtype_are_accepted() -> None:
    sol = au.LQRSolution(0.1, 0.9)
    expected = sol.value(np.array([1.0, -2.0]))
    for dtype in ("int8", "int64", "float16", "float32", ">f8", "longdouble"):
        np.testing.assert_array_equal(sol.value(np.array([1, -2]).astype(dtype)), expected)
    np.testing.assert_array_equal(sol.value(np.array([1, 2], dtype=np.uint16)), sol.value([1, 2]))
    np.testing.assert_array_equal(sol.value([1, -2]), expected)
    np.testing.assert_array_equal(sol.value(np.arange(-4.0, 4.0)[::4]), sol.value([-4.0, 0.0]))
    assert isinstance(sol.value(np.float32(1.0)), float)


def test_results_that_overflow_float64_are_refused() -> None:
    sol = au.LQRSolution(0.1, 0.9)
    for call, what in [
        (lambda: au.lqr_step(1e308, 0.0, 0.1, 0.9), "reward"),
        (lambda: au.lqr_step(0.0, [0.0, 1e303], 1e6, 0.9), "next state"),
        (lambda: sol.value([1.0, 1e200]), "value"),
        (lambda: sol.advantage(1e200, 0.5), "advantage"),
        (lambda: sol.q_value(0.5, 1e200), "Q value"),
    ]:
        raises(ValueError, f"{what}.* overflows float64", call)
    # The largest inputs that fit still give finite numbers.
    _, r = au.lqr_step(1e150, 1e150, 0.1, 0.9)
    assert math.isfinite(r) and r < 0


def test_observation_bounds_beyond_float32_are_refused() -> None:
    # The float32 observation box would be infinite.
    too_wide = {"init_range": (0, 2e38), "episode_time": None}  # x_bound = 2 * 2e38
    for cls in (au.LQREnv, lambda **kw: au.LQRVectorEnv(2, **kw)):
        raises(ValueError, "^the observation bound x_bound", lambda cls=cls: cls(x_bound=1e39))
        raises(ValueError, "implied by init_range", lambda cls=cls: cls(**too_wide))
    assert np.isfinite(au.LQREnv(init_range=(0, 1e38), episode_time=None).observation_space.high)


def test_tiny_dt_works() -> None:
    for dt in (1e-320, 5e-324):
        env = au.LQREnv(dt=dt)
        assert env.metadata["render_fps"] == 10**6
        assert env.max_episode_steps == 2**64 - 1
        env.reset(seed=0)
        _, r, terminated, truncated, info = env.step(np.array([0.5], dtype=np.float32))
        assert r <= 0 and not (terminated or truncated) and abs(info["x"]) <= 1
        vec = gym.make_vec("advantage_updating/LQR-v0", num_envs=2, dt=dt)
        vec.reset(seed=0)
        assert np.all(vec.step(np.zeros((2, 1)))[1] <= 0)
    assert au.LQREnv(dt=1e-3).metadata["render_fps"] == 1000


# -- threads ----------------------------------------------------------------------------


def _busy_error(run: Callable[[], Any], probe: Callable[[], Any]) -> BaseException | None:
    """Runs ``run`` in a thread and calls ``probe`` until it fails or the thread ends."""
    thread = threading.Thread(target=run)
    thread.start()
    try:
        while thread.is_alive():
            try:
                probe()
            except RuntimeError as e:
                return e
        return None
    finally:
        thread.join()


#: Calls into a learner other than ``learn``: each must get the same clear message while
#: another thread is inside ``learn`` (not pyo3's bare "Already mutably borrowed").
LEARNER_PROBES: dict[str, Callable[[Any], Any]] = {
    "learn": lambda learner: learner.learn(1),
    "a weight": lambda learner: learner.w2,
    "a setting": lambda learner: learner.dt,
    "system": lambda learner: learner.system,
    "weight matrices": lambda learner: (
        learner.advantage_matrices
        if isinstance(learner, au.AdvantageUpdating)
        else learner.q_matrices
    ),
    "policy_gains": lambda learner: learner.policy_gains,
    "act": lambda learner: learner.act(np.zeros(10_000)),
    "pickle": lambda learner: pickle.dumps(learner),
    "repr": repr,
}


@pytest.mark.parametrize("probe", list(LEARNER_PROBES))
@pytest.mark.parametrize("cls", [au.AdvantageUpdating, au.QLearning])
def test_a_learner_in_use_by_another_thread_says_so(cls: type, probe: str) -> None:
    learners = cls(n_systems=10_000)
    e = _busy_error(lambda: learners.learn(5_000), lambda: LEARNER_PROBES[probe](learners))
    assert e is not None and "in use by another thread" in str(e), e
    assert cls.__name__ in str(e)
    # And the object is still whole afterwards.
    assert learners.steps_taken >= 5_000 and learners.learn(1).steps == 1


def _busy_errors(
    run: Callable[[], Any], probes: dict[str, Callable[[], Any]]
) -> dict[str, BaseException | None]:
    """``_busy_error`` for several probes during one run of ``run``: each probe in turn is
    called until it fails or the thread ends."""
    thread = threading.Thread(target=run)
    thread.start()
    errors: dict[str, BaseException | None] = {}
    try:
        for name, probe in probes.items():
            errors[name] = None
            while thread.is_alive():
                try:
                    probe()
                except RuntimeError as e:
                    errors[name] = e
                    break
    finally:
        thread.join()
    return errors


@pytest.mark.parametrize("cls", [au.AdvantageUpdating, au.QLearning])
def test_an_lq_learner_in_use_by_another_thread_says_so(cls: type) -> None:
    system = au.LinearQuadratic.preset("double_integrator", dt=0.03)
    n = 5_000
    learners = cls(n_systems=n, system=system)
    x, u, r = np.zeros((n, 2)), np.zeros((n, 1)), np.zeros(n)
    state = learners.__getstate__()
    probes: dict[str, Callable[[], Any]] = {
        "learn": lambda: learners.learn(1),
        "policy_gains": lambda: learners.policy_gains,
        "repr": lambda: repr(learners),
        "update": lambda: learners.update(x, u, r, x),
        "act": lambda: learners.act(x),
        "act exploring": lambda: learners.act(x, explore=True),
        "pickle": lambda: pickle.dumps(learners),
        "__getstate__": learners.__getstate__,
        "__setstate__": lambda: learners.__setstate__(state),
    }
    if cls is au.AdvantageUpdating:
        mats = learners.advantage_matrices
        probes.update(
            {
                "normalize": lambda: learners.normalize(x, u),
                "value": lambda: learners.value(x),
                "advantage": lambda: learners.advantage(x, u),
                "advantage_ref": lambda: learners.advantage_ref(x),
                "advantage_matrices": lambda: learners.advantage_matrices,
                "set advantage_matrices": lambda: setattr(learners, "advantage_matrices", mats),
                "set value_matrices": lambda: setattr(
                    learners, "value_matrices", np.zeros((n, 2, 2))
                ),
            }
        )
    else:
        mats = learners.q_matrices
        probes.update(
            {
                "q_value": lambda: learners.q_value(x, u),
                "max_q_value": lambda: learners.max_q_value(x),
                "q_matrices": lambda: learners.q_matrices,
                "set q_matrices": lambda: setattr(learners, "q_matrices", mats),
            }
        )
    errors = _busy_errors(lambda: learners.learn(3_000), probes)
    for name, e in errors.items():
        assert e is not None and "in use by another thread" in str(e), (name, e)
        assert cls.__name__ in str(e), name
    # And the object is still whole afterwards.
    assert learners.steps_taken >= 3_000 and learners.learn(1).steps == 1


def test_a_vector_env_in_use_by_another_thread_says_so() -> None:
    n = 2**18
    env = au.LQRVectorEnv(n, **ENV)
    env.reset(seed=0)
    actions = np.zeros(n, dtype=np.float32)

    seen: list[BaseException] = []

    def run() -> None:
        for _ in range(200):
            if seen:
                return
            env.step(actions)

    # A second step, and reading its state (here through pickling), say the same.
    for call in (lambda: env.step(actions), lambda: pickle.dumps(env)):
        seen.clear()

        def probe(call: Callable[[], Any] = call) -> None:
            try:
                call()
            except RuntimeError as err:
                seen.append(err)
                raise

        e = _busy_error(run, probe)
        assert e is not None and "in use by another thread" in str(e), e


def test_a_tiny_dt_is_solved_not_refused() -> None:
    # This test once checked that the refusal at dt = 1e-320 printed dt briefly; the double
    # integrator is solvable there (the continuous-time problem's gain, to rounding), and is
    # now solved (tests/test_linear_quadratic.py). Brief floats in messages are checked in
    # tests/test_hardening_systems.py.
    k = au.LinearQuadratic.preset("double_integrator", dt=1e-320).K
    k0 = au.LinearQuadratic.preset("double_integrator", dt=0.0).K
    assert abs(k - k0).max() <= 1e-12 * abs(k0).max()
