"""Property tests over every public constructor, method and array argument (hypothesis):
for any input, a valid result or a clear, ordinary exception (TypeError or ValueError with
a message, gymnasium's ResetNeeded for stepping before a reset); never a crash, a pyo3
PanicException, a hang or a non-finite number where a finite one is promised.

Inputs mix valid values with what breaks things: NaN, inf, huge and negative numbers,
integers beyond 64 bits, bools, complex numbers, strings, None, arrays of every dtype
family and of odd shapes (0-d, empty, 2-d, non-contiguous), masked arrays. Sizes are kept
small (or far beyond any limit), so that every example runs in milliseconds.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import advantage_updating as au

# 200 examples per test, a few seconds in all; FUZZ_EXAMPLES=5000 for a deeper search.
FUZZ = settings(
    max_examples=int(os.environ.get("FUZZ_EXAMPLES", "200")),
    deadline=5000,  # ms: a hang fails, a loaded machine does not
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

OK_ERRORS = (TypeError, ValueError, ResetNeeded)

floats = st.floats(allow_nan=True, allow_infinity=True)
reals = st.one_of(
    floats,
    st.floats(-2.0, 2.0),
    st.sampled_from([0.0, 1e-320, 5e-324, 1e-7, 0.03, 0.9, 1.0, 1e6, 1e308, -0.0]),
    st.integers(-(2**70), 2**70),
    st.just(np.float32(0.5)),
    st.just(np.int64(1)),
)
junk = st.one_of(
    st.none(),
    st.booleans(),
    st.complex_numbers(max_magnitude=2.0),
    st.text(max_size=3),
    st.just(np.bool_(True)),
    st.just(object()),
    st.just([1.0, "a"]),
)
scalars = st.one_of(reals, reals, reals, junk)


def mostly(valid: st.SearchStrategy[Any], other: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    """``valid`` three times in four, so that objects get built and their methods fuzzed."""
    return st.one_of(valid, valid, valid, other)


unit = st.floats(0.05, 1.0)
small_dt = st.sampled_from([0.0, 1e-320, 1e-6, 0.01, 0.03, 0.5, 1e6])
# Sizes: small, or far beyond every limit (never large and valid: that would be slow).
sizes = st.one_of(st.integers(-2, 6), st.integers(2**32, 2**80), st.integers(-(2**80), -1), junk)
seeds = st.one_of(st.none(), st.integers(-5, 2**64 + 5), st.integers(0, 2**200), junk)

dtypes = st.sampled_from(
    [
        *("float64", "float32", "float16", ">f8", "int64", "uint8", "int8", "bool"),
        *("complex128", "datetime64[s]", "timedelta64[ms]", "<U2", "S2"),
    ]
)


def shaped(n: int | None = None) -> st.SearchStrategy[Any]:
    """Arrays of any dtype family, 0-d to 2-d (or of shape (n,) and neighbours)."""
    shape = (
        hnp.array_shapes(min_dims=0, max_dims=2, min_side=0, max_side=4)
        if n is None
        else st.sampled_from([(n,), (n,), (n,), (n, 1), (max(n - 1, 0),), (), (n + 1,)])
    )
    plain = hnp.arrays(dtypes, shape)
    return st.one_of(
        plain,
        plain.map(lambda a: a[::-1] if a.ndim else a),  # negative strides
        hnp.arrays(np.float64, shape, elements=st.floats(-1.5, 1.5)),
        hnp.arrays(np.float64, shape, elements=st.floats(-1.5, 1.5)).map(
            lambda a: np.ma.masked_array(a, mask=np.zeros(a.shape, dtype=bool))
        ),
        st.lists(st.floats(-1.5, 1.5), max_size=5),
    )


def arrays(n: int | None = None) -> st.SearchStrategy[Any]:
    return st.one_of(shaped(n), shaped(n), scalars)


def check(call: Callable[[], Any]) -> Any:
    """``call()``'s result, or None if it raised an allowed exception with a message."""
    try:
        return call()
    except OK_ERRORS as e:
        assert str(e), f"{type(e).__name__} without a message"
        return None
    # Anything else (OverflowError, SystemError, pyo3's PanicException, ...) fails the test.


def check_size(call: Callable[[], Any]) -> Any:
    """As :func:`check`, also allowing the MemoryError of a size that cannot be allocated,
    said before allocating it."""
    try:
        return check(call)
    except MemoryError as e:
        assert "needs more memory than can be allocated" in str(e), e
        return None


def assert_finite(*values: Any) -> None:
    for v in values:
        assert np.all(np.isfinite(v)), v


@FUZZ
@given(dt=scalars, gamma=scalars, x=arrays(), u=arrays())
def test_lqr_functions(dt: Any, gamma: Any, x: Any, u: Any) -> None:
    if (r := check(lambda: au.discount_integrals(dt, gamma))) is not None:
        assert_finite(*r)
    if (r := check(lambda: au.lqr_step(x, u, dt, gamma))) is not None:
        assert_finite(*r)
    sol = check(lambda: au.LQRSolution(dt, gamma))
    if sol is None:
        return
    assert_finite(sol.k1, sol.k2, sol.k3)
    for f in (sol.policy, sol.value):
        if (r := check(lambda f=f: f(x))) is not None:
            assert_finite(r)
    for g in (sol.advantage, sol.q_value):
        if (r := check(lambda g=g: g(x, u))) is not None:
            assert_finite(r)


@FUZZ
@given(
    kwargs=st.fixed_dictionaries(
        {},
        optional={
            "dt": mostly(small_dt.filter(bool), scalars),
            "gamma": mostly(unit, scalars),
            "reward_noise_std": mostly(st.floats(0.0, 2.0), scalars),
            "init_range": mostly(
                st.tuples(st.floats(-2, 0), st.floats(0, 2)), st.tuples(scalars, scalars) | junk
            ),
            "episode_time": mostly(st.none() | st.floats(0.0, 20.0), scalars),
            "x_bound": mostly(st.none() | st.floats(0.0, 50.0), scalars),
            "render_mode": st.sampled_from([None, "rgb_array", "human"]),
        },
    ),
    seed=seeds,
    x0=scalars,
    actions=st.lists(arrays(1), min_size=1, max_size=4),
)
def test_env(kwargs: dict[str, Any], seed: Any, x0: Any, actions: list[Any]) -> None:
    env = check(lambda: au.LQREnv(**kwargs))
    if env is None:
        return
    check(lambda: env.step(np.zeros(1, dtype=np.float32)))  # before reset: ResetNeeded
    check(lambda: env.reset(seed=seed, options={"x0": x0}))
    if check(lambda: env.reset(seed=seed)) is None:
        env.reset()
    for a in actions:
        out = check(lambda a=a: env.step(a))
        if out is not None:
            obs, reward, terminated, truncated, _ = out
            assert env.observation_space.contains(obs) and math.isfinite(reward)
            if terminated or truncated:
                env.reset()
    frame = env.render()
    assert frame is None or frame.shape == (64, 256, 3)


@FUZZ
@given(
    num_envs=mostly(st.integers(1, 5), sizes),
    kwargs=st.fixed_dictionaries(
        {},
        optional={
            "dt": mostly(small_dt.filter(bool), scalars),
            "reward_noise_std": mostly(st.floats(0.0, 2.0), scalars),
            "episode_time": mostly(st.none() | st.floats(0.0, 20.0), scalars),
            "max_episode_steps": mostly(st.none() | st.integers(1, 10), sizes),
            "autoreset_mode": st.one_of(
                st.sampled_from(["NextStep", "SameStep", "Disabled"]), junk
            ),
            "num_threads": mostly(st.integers(1, 4), sizes),
        },
    ),
    seed=st.one_of(seeds, st.lists(seeds, max_size=4)),
    x0=arrays(),
    mask=arrays(),
    data=st.data(),
)
def test_vector_env(
    num_envs: Any, kwargs: dict[str, Any], seed: Any, x0: Any, mask: Any, data: Any
) -> None:
    env = check(lambda: au.LQRVectorEnv(num_envs, **kwargs))
    if env is None:
        return
    n = env.num_envs
    check(lambda: env.step(np.zeros(n)))  # before reset: ResetNeeded
    check(lambda: env.reset(seed=seed))
    check(lambda: env.reset(options={"x0": x0, "reset_mask": mask}))
    env.reset(seed=0)
    for a in data.draw(st.lists(arrays(n), min_size=1, max_size=4)):
        out = check(lambda a=a: env.step(a))
        if out is not None:
            obs, reward, terminated, truncated, _ = out
            assert obs.shape == (n, 1) and np.all(np.isfinite(reward))
            if env.autoreset_mode.value == "Disabled" and (terminated | truncated).any():
                env.reset(options={"reset_mask": terminated | truncated})


LEARNER_ARGS = {
    "dt": mostly(small_dt, scalars),
    "gamma": mostly(unit, scalars),
    "alpha": mostly(unit, scalars),
    "reward_noise_std": mostly(st.floats(0.0, 2.0), scalars),
    "explore_prob": mostly(st.floats(0.0, 1.0), scalars),
    "seed": mostly(st.integers(0, 2**64 - 1), seeds),
}
AU_ARGS = {
    **LEARNER_ARGS,
    "beta": mostly(unit, scalars),
    "omega": mostly(unit, scalars),
    "normalizations_per_step": mostly(st.integers(0, 3), sizes),
}


@FUZZ
@given(
    cls=st.sampled_from([au.AdvantageUpdating, au.QLearning]),
    n_systems=mostly(st.integers(1, 5), sizes),
    kwargs=st.data(),
    data=st.data(),
)
def test_learners(cls: Any, n_systems: Any, kwargs: Any, data: Any) -> None:
    args = AU_ARGS if cls is au.AdvantageUpdating else LEARNER_ARGS
    kw = kwargs.draw(st.fixed_dictionaries({}, optional=args))
    learners = check(lambda: cls(n_systems, **kw))
    if learners is None:
        return
    n = learners.n_systems
    steps = data.draw(st.one_of(st.integers(-2, 40), st.integers(2**64, 2**70), junk))
    tol = data.draw(st.one_of(st.none(), scalars))
    if (r := check(lambda: learners.learn(steps, tol=tol))) is not None:
        assert r.steps <= steps
        assert math.isfinite(r.policy_error) or r.diverged
    x, u, reward, x_next = (data.draw(arrays(n)) for _ in range(4))
    for call in (
        lambda: learners.act(x, explore=True),
        lambda: learners.act(x),
        lambda: learners.update(x, u, reward, x_next),
        lambda: (
            learners.update(x, u, reward)
            if isinstance(learners, au.AdvantageUpdating)
            else learners.q_value(x, u)
        ),
        lambda: setattr(learners, "w2", x),
        lambda: setattr(
            learners,
            "advantage_matrices" if isinstance(learners, au.AdvantageUpdating) else "q_matrices",
            data.draw(st.one_of(hnp.arrays(np.float64, (n, 2, 2)), shaped())),
        ),
    ):
        if (r := check(call)) is not None:
            assert_finite(r)
    if isinstance(learners, au.AdvantageUpdating):
        for call in (
            lambda: learners.normalize(x, u),
            lambda: learners.value(x),
            lambda: learners.advantage(x, u),
            lambda: setattr(learners, "w1", u),
        ):
            if (r := check(call)) is not None:
                assert_finite(r)
    assert learners.policy_gains.shape == (n,)


def matrices(k: int, j: int) -> st.SearchStrategy[Any]:
    """k x j matrices: valid-looking small ones, symmetric PSD ones, or anything."""
    small = hnp.arrays(np.float64, (k, j), elements=st.floats(-2.0, 2.0))
    return st.one_of(small, small, shaped(), scalars)


@FUZZ
@given(
    n=st.integers(1, 3),
    m=st.integers(1, 2),
    data=st.data(),
    dt=mostly(small_dt, scalars),
    gamma=mostly(unit, scalars),
)
def test_linear_quadratic(n: int, m: int, data: Any, dt: Any, gamma: Any) -> None:
    a, b = data.draw(matrices(n, n)), data.draw(matrices(n, m))
    q = data.draw(st.one_of(st.just(np.eye(n)), matrices(n, n)))
    r = data.draw(st.one_of(st.just(np.eye(m)), matrices(m, m)))
    s = check(lambda: au.LinearQuadratic(a, b, q, r, dt=dt, gamma=gamma))
    if s is None:
        return
    assert_finite(s.K, s.P, s.S, s.Ad, s.Bd, s.reward_matrix)
    x, u = data.draw(arrays(n)), data.draw(arrays(m))
    for call in (
        lambda: s.policy(x),
        lambda: s.value(x),
        lambda: s.advantage(x, u),
        lambda: s.q_value(x, u),
        lambda: s.reward(x, u),
        lambda: s.step(x, u),
    ):
        if (out := check(call)) is not None:
            assert_finite(*(out if isinstance(out, tuple) else (out,)))


LQ_SYSTEMS = [
    au.LinearQuadratic.preset("paper", dt=0.1),
    au.LinearQuadratic.preset("double_integrator", dt=0.03),
    au.LinearQuadratic.preset("paper", dt=0.0),
    au.LinearQuadratic.preset("random", n_states=3, n_actions=2, seed=1, dt=0.1),
]
LQ_LEARNER_ARGS = {
    "alpha": mostly(unit, scalars),
    "reward_noise_std": mostly(st.floats(0.0, 2.0), scalars),
    "explore_prob": mostly(st.floats(0.0, 1.0), scalars),
    "seed": mostly(st.integers(0, 2**64 - 1), seeds),
    "maximizer": st.one_of(st.sampled_from(["linear", "linear", "box"]), junk),
    # The 1-D arguments a system carries itself: None, or refused with system=.
    "dt": st.one_of(st.none(), small_dt, scalars),
    "gamma": st.one_of(st.none(), unit, scalars),
    "divergence_bound": st.one_of(st.none(), unit, scalars),
}
LQ_AU_ARGS = {
    **LQ_LEARNER_ARGS,
    "beta": mostly(unit, scalars),
    "omega": mostly(unit, scalars),
    "normalizations_per_step": mostly(st.integers(0, 3), sizes),
}


@FUZZ
@given(
    cls=st.sampled_from([au.AdvantageUpdating, au.QLearning]),
    system=st.sampled_from(LQ_SYSTEMS),
    n_systems=mostly(st.integers(1, 5), sizes),
    kwargs=st.data(),
    data=st.data(),
)
def test_lq_learners(cls: Any, system: Any, n_systems: Any, kwargs: Any, data: Any) -> None:
    args = LQ_AU_ARGS if cls is au.AdvantageUpdating else LQ_LEARNER_ARGS
    kw = kwargs.draw(st.fixed_dictionaries({}, optional=args))
    learners = check_size(lambda: cls(n_systems, system=system, **kw))
    if learners is None:
        return
    k, n, m = learners.n_systems, system.n_states, system.n_actions
    steps = data.draw(st.one_of(st.integers(-2, 40), st.integers(2**64, 2**70), junk))
    tol = data.draw(st.one_of(st.none(), scalars))
    if (r := check(lambda: learners.learn(steps, tol=tol))) is not None:
        assert r.steps <= steps
        assert math.isfinite(r.policy_error) or r.diverged
    rows = st.one_of(hnp.arrays(np.float64, (k, n), elements=st.floats(-1.5, 1.5)), shaped())
    acts = st.one_of(hnp.arrays(np.float64, (k, m), elements=st.floats(-1.0, 1.0)), shaped())
    x, x_next = data.draw(rows), data.draw(rows)
    u, reward = data.draw(acts), data.draw(arrays(k))
    calls = [
        lambda: learners.act(x, explore=True),
        lambda: learners.act(x),
        lambda: learners.update(x, u, reward, x_next),
        lambda: learners.update(x, u, reward, None),
    ]
    if cls is au.AdvantageUpdating:
        calls += [
            lambda: learners.normalize(x, u),
            lambda: learners.value(x),
            lambda: learners.advantage(x, u),
            lambda: learners.advantage_ref(x),
            lambda: setattr(learners, "value_matrices", data.draw(shaped())),
        ]
    else:
        calls += [
            lambda: learners.q_value(x, u),
            lambda: setattr(learners, "q_matrices", data.draw(shaped())),
        ]
    for call in calls:
        if (r := check(call)) is not None:
            assert_finite(r)
    assert learners.policy_gains.shape == (k, m, n)
    assert math.isfinite(learners.policy_error) or learners.diverged.any()


LQ_ENV_ARGS = {
    "system": st.one_of(
        st.sampled_from(["double_integrator", "paper", "random"]), st.sampled_from(LQ_SYSTEMS), junk
    ),
    "dt": mostly(st.none() | small_dt.filter(bool), scalars),
    "n_states": mostly(st.integers(1, 3), sizes),
    "n_actions": mostly(st.integers(1, 2), sizes),
    "system_seed": mostly(st.integers(0, 5), seeds),
    "reward_noise_std": mostly(st.floats(0.0, 2.0), scalars),
    "episode_time": mostly(st.none() | st.floats(0.0, 5.0), scalars),
    "max_episode_steps": mostly(st.none() | st.integers(1, 10), sizes),
}


@FUZZ
@given(
    num_envs=mostly(st.integers(1, 4), sizes),
    kwargs=st.fixed_dictionaries({}, optional=LQ_ENV_ARGS),
    seed=seeds,
    data=st.data(),
)
def test_lq_envs(num_envs: Any, kwargs: dict[str, Any], seed: Any, data: Any) -> None:
    single = check(lambda: au.LinearQuadraticEnv(**kwargs))
    vec = check_size(lambda: au.LinearQuadraticVectorEnv(num_envs, **kwargs))
    for env in (single, vec):
        if env is None:
            continue
        check(lambda env=env: env.reset(seed=seed))
        env.reset(seed=0)
        shape = env.action_space.shape
        for a in data.draw(
            st.lists(st.one_of(hnp.arrays(np.float64, shape), arrays()), max_size=3)
        ):
            out = check(lambda a=a, env=env: env.step(a))
            if out is not None:
                obs, reward, terminated, truncated, _ = out
                assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
                if env is single and (terminated or truncated):
                    env.reset()


sb3 = pytest.importorskip("stable_baselines3")


@FUZZ
@given(num_envs=st.integers(1, 4), seed=seeds, x0=scalars, data=st.data())
def test_sb3_adapter(num_envs: int, seed: Any, x0: Any, data: Any) -> None:
    from advantage_updating.sb3 import LQRVecEnv, make_vec_env

    assert check(lambda: LQRVecEnv(data.draw(junk))) is None
    venv = make_vec_env(num_envs, dt=0.5, episode_time=2.0)
    check(lambda: venv.seed(seed))
    venv.set_options({"x0": x0})
    check(venv.reset)
    venv.set_options({})
    venv.reset()
    for a in data.draw(st.lists(arrays(num_envs), min_size=1, max_size=4)):
        venv.step_async(a)
        if (out := check(venv.step_wait)) is not None:
            obs, reward, _, _ = out
            assert obs.shape == (num_envs, 1) and np.all(np.isfinite(reward))
