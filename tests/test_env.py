"""LQREnv: the gymnasium environment, against gymnasium's and stable-baselines3's checkers."""

from __future__ import annotations

import copy
import math
import pickle
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env

import advantage_updating as au


def rollout(env: au.LQREnv, actions, seed: int | None = None):
    obs, _ = env.reset(seed=seed)
    out = [obs.copy()]
    for a in actions:
        obs, r, term, trunc, info = env.step(np.array([a], dtype=np.float32))
        out.append((obs.copy(), r, term, trunc, info["x"]))
        if term or trunc:
            break
    return out


# -- peers' checkers -----------------------------------------------------------------------


@pytest.mark.parametrize("kwargs", [{}, {"dt": 0.01, "reward_noise_std": 0.5}, {"dt": 1.0}])
def test_gymnasium_check_env_on_the_registered_env(kwargs) -> None:
    env = gymnasium.make("advantage_updating/LQR-v0", render_mode="rgb_array", **kwargs)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []


@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_stable_baselines3_check_env(render_mode) -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(au.LQREnv(reward_noise_std=0.1, render_mode=render_mode), warn=True)
    assert [str(w.message) for w in caught] == []


def test_make_passes_arguments_and_exposes_the_step_discount() -> None:
    env = gymnasium.make("advantage_updating/LQR-v0", dt=0.01, gamma=0.5)
    inner = env.unwrapped
    assert isinstance(inner, au.LQREnv)
    assert (inner.dt, inner.gamma) == (0.01, 0.5)
    assert inner.step_discount == pytest.approx(0.5**0.01, rel=1e-15)
    assert inner.solution == au.LQRSolution(0.01, 0.5)


# -- the dynamics ----------------------------------------------------------------------------


def test_steps_are_the_exact_step_and_reward() -> None:
    env = au.LQREnv(dt=0.05, gamma=0.8)
    obs, info = env.reset(seed=3)
    x = info["x"]
    assert obs.dtype == np.float32 and obs[0] == np.float32(x)
    for a in [0.3, -1.0, 0.9, 0.0]:
        obs, r, *_, info = env.step(np.array([a], dtype=np.float32))
        x_next, r_exact = au.lqr_step(x, float(np.float32(a)), 0.05, 0.8)
        assert info["x"] == x_next and r == r_exact
        x = x_next


def test_actions_outside_the_bounds_are_clipped() -> None:
    a, b = au.LQREnv(), au.LQREnv()
    a.reset(seed=0)
    b.reset(seed=0)
    assert a.step(np.array([5.0], dtype=np.float32))[1:] == b.step(np.array([1.0]))[1:]
    assert a.step(np.array([-7.0]))[4]["x"] == b.step(-1.0)[4]["x"]


def test_episodes_last_a_fixed_physical_time() -> None:
    for dt, steps in [(0.03, 334), (0.1, 100), (0.01, 1000), (0.3, 34)]:
        env = au.LQREnv(dt=dt, episode_time=10.0)
        assert env.max_episode_steps == steps == math.ceil(round(10.0 / dt, 9))
        out = rollout(env, [0.0] * (steps + 5), seed=0)
        assert len(out) == steps + 1
        assert out[-1][3] and not out[-1][2]  # truncated, not terminated
        assert not any(o[3] for o in out[1:-1])


def test_a_time_limited_episode_never_leaves_the_observation_space() -> None:
    env = au.LQREnv(dt=0.03, episode_time=10.0)
    high = env.observation_space.high[0]
    assert high >= 1.0 + 334 * 0.03
    for push in (1.0, -1.0):
        out = rollout(env, [push] * 400, seed=None)
        env.reset(options={"x0": push})  # start at the edge of the initial range
        for _ in range(334):
            obs, _, term, trunc, info = env.step(np.array([push], dtype=np.float32))
            assert not term and env.observation_space.contains(obs)
        assert trunc and abs(info["x"]) == pytest.approx(1.0 + 334 * 0.03, rel=1e-12)
        assert len(out) == 335


def test_leaving_a_smaller_bound_terminates_with_a_clipped_observation() -> None:
    env = au.LQREnv(dt=0.5, x_bound=2.0, episode_time=None)
    assert env.max_episode_steps is None
    env.reset(options={"x0": 1.0})
    assert not env.step(1.0)[2]
    obs, _, term, trunc, info = env.step(1.0)
    assert not term and info["x"] == 2.0
    obs, _, term, trunc, info = env.step(1.0)
    assert term and not trunc and info["x"] == 2.5
    assert obs[0] == np.float32(2.0) and env.observation_space.contains(obs)
    with pytest.raises(ResetNeeded):
        env.step(0.0)


def test_reward_noise_is_gaussian_with_the_given_std() -> None:
    quiet, noisy = au.LQREnv(dt=0.1), au.LQREnv(dt=0.1, reward_noise_std=0.25)
    diffs = []
    for seed in range(40):
        a = rollout(quiet, [0.2] * 100, seed=seed)
        b = rollout(noisy, [0.2] * 100, seed=seed)
        assert np.array_equal(a[0], b[0])  # same initial state: the noise has its own draws
        diffs += [rb[1] - ra[1] for ra, rb in zip(a[1:], b[1:], strict=True)]
    d = np.array(diffs)
    assert len(d) == 4000
    assert abs(d.mean()) < 4 * 0.25 / math.sqrt(len(d))
    assert abs(d.std() / 0.25 - 1) < 0.05


# -- seeding, copies -------------------------------------------------------------------------


def test_seeding_reproduces_and_distinguishes_episodes() -> None:
    env = au.LQREnv(reward_noise_std=0.1)
    actions = np.linspace(-1, 1, 50)
    first = rollout(env, actions, seed=123)
    again = rollout(env, actions, seed=123)
    other = rollout(env, actions, seed=124)
    assert str(first) == str(again)
    assert str(first) != str(other)
    # Unseeded resets continue the stream; a fresh unseeded env starts from entropy.
    x1 = env.reset()[1]["x"]
    x2 = env.reset()[1]["x"]
    assert x1 != x2
    assert -1.0 <= x1 <= 1.0


def test_initial_states_are_uniform_on_the_configured_range() -> None:
    env = au.LQREnv(init_range=(0.5, 2.0))
    env.reset(seed=0)
    xs = np.array([env.reset()[1]["x"] for _ in range(4000)])
    assert xs.min() >= 0.5 and xs.max() < 2.0
    assert abs(xs.mean() - 1.25) < 0.02 and abs(xs.std() - 1.5 / math.sqrt(12)) < 0.02


@pytest.mark.parametrize("clone", [copy.deepcopy, lambda e: pickle.loads(pickle.dumps(e))])
def test_a_copy_mid_episode_continues_identically(clone) -> None:
    env = au.LQREnv(reward_noise_std=0.3)
    env.reset(seed=5)
    for _ in range(7):
        env.step(0.4)
    twin = clone(env)
    for a in np.linspace(-1, 1, 20):
        assert str(env.step(a)) == str(twin.step(a))


# -- rendering -------------------------------------------------------------------------------


def test_rgb_array_render_shows_the_state() -> None:
    env = au.LQREnv(render_mode="rgb_array")
    env.reset(options={"x0": -1.0})
    left = env.render()
    env.reset(options={"x0": 1.0})
    right = env.render()
    assert left.shape == right.shape == (64, 256, 3) and left.dtype == np.uint8
    red = lambda f: np.nonzero((f[..., 0] > 150) & (f[..., 1] < 80))[1].mean()  # noqa: E731
    assert red(left) < 128 < red(right)
    assert au.LQREnv().render() is None


# -- bad input -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "exc", "name"),
    [
        ({"dt": 0.0}, ValueError, "dt"),
        ({"dt": -0.1}, ValueError, "dt"),
        ({"dt": math.nan}, ValueError, "dt"),
        ({"dt": math.inf}, ValueError, "dt"),
        ({"dt": "0.1"}, TypeError, "dt"),
        ({"gamma": 0.0}, ValueError, "gamma"),
        ({"gamma": 1.5}, ValueError, "gamma"),
        ({"gamma": math.nan}, ValueError, "gamma"),
        ({"gamma": None}, TypeError, "gamma"),
        ({"reward_noise_std": -1.0}, ValueError, "reward_noise_std"),
        ({"reward_noise_std": math.inf}, ValueError, "reward_noise_std"),
        ({"init_range": (1.0, -1.0)}, ValueError, "init_range"),
        ({"init_range": 1.0}, TypeError, "init_range"),
        ({"episode_time": 0.0}, ValueError, "episode_time"),
        ({"episode_time": math.nan}, ValueError, "episode_time"),
        ({"x_bound": 0.5}, ValueError, "x_bound"),
        ({"render_mode": "human"}, ValueError, "render_mode"),
    ],
)
def test_bad_constructor_arguments(kwargs, exc, name) -> None:
    with pytest.raises(exc, match=name):
        au.LQREnv(**kwargs)


@pytest.mark.parametrize(
    ("action", "exc", "match"),
    [
        (np.array([np.nan], dtype=np.float32), ValueError, "finite"),
        (np.array([np.inf]), ValueError, "finite"),
        (np.zeros(2, dtype=np.float32), ValueError, "shape"),
        (np.zeros((1, 1), dtype=np.float32), ValueError, "shape"),
        (np.array(["a"]), TypeError, "dtype"),
        ("0.5", TypeError, "action"),
        (None, TypeError, "action"),
        (True, TypeError, "action"),
    ],
)
def test_bad_actions(action, exc, match) -> None:
    env = au.LQREnv()
    env.reset(seed=0)
    with pytest.raises(exc, match=match):
        env.step(action)


def test_bad_reset_arguments_and_order() -> None:
    env = au.LQREnv()
    with pytest.raises(ResetNeeded):
        env.step(np.zeros(1, dtype=np.float32))
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"x": 0.1})
    with pytest.raises(ValueError, match="x0"):
        env.reset(options={"x0": 1e9})
    with pytest.raises(ValueError, match="x0"):
        env.reset(options={"x0": math.nan})
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=-1)
    with pytest.raises(TypeError, match="seed"):
        env.reset(seed=1.5)


@pytest.mark.parametrize(
    ("call", "exc", "match"),
    [
        (lambda: au.LQRSolution(-1e-3, 0.9), ValueError, r"dt must be .* \[0, "),
        (lambda: au.LQRSolution(math.nan, 0.9), ValueError, "dt"),
        (lambda: au.LQRSolution(0.1, 0.0), ValueError, r"gamma must be in \(0, 1\]"),
        (lambda: au.LQRSolution(0.1, 1.0 + 1e-12), ValueError, "gamma"),
        (lambda: au.lqr_step(0.0, 0.0, 0.1, -0.5), ValueError, "gamma"),
        (lambda: au.lqr_step([0.0, math.nan], 0.0, 0.1, 0.9), ValueError, "x must be finite"),
        (lambda: au.lqr_step(0.0, math.inf, 0.1, 0.9), ValueError, "u must be finite"),
        (lambda: au.lqr_step(np.zeros(2), np.zeros(3), 0.1, 0.9), ValueError, "broadcast"),
        (lambda: au.LQRSolution(0.1, 0.9).value(["a"]), TypeError, "x must be .* real numbers"),
        (lambda: au.LQRSolution(0.1, 0.9).advantage(0.0, [math.nan]), ValueError, "u must"),
        (lambda: au.discount_integrals(-1.0, 0.9), ValueError, "dt"),
    ],
)
def test_bad_input_to_the_functions(call, exc, match) -> None:
    with pytest.raises(exc, match=match):
        call()


def test_type_errors_name_the_argument() -> None:
    # In the message itself, not only in pyo3's exception note (which Python 3.10 lacks).
    for call, name in [
        (lambda: au.LQRSolution("0.1", 0.9), "dt"),
        (lambda: au.LQRSolution(0.1, None), "gamma"),
        (lambda: au.lqr_step(0.0, 0.0, 0.1, "0.9"), "gamma"),
        (lambda: au.discount_integrals([0.1], 0.9), "dt"),
    ]:
        with pytest.raises(TypeError, match=f"^{name} must be a real number"):
            call()
