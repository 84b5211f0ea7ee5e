"""LinearQuadratic-v0: the single environment against the exact model and LQREnv, the
native vector environment against gymnasium's SyncVectorEnv (exactly), and both checkers."""

from __future__ import annotations

import pickle
import warnings
from typing import Any

import gymnasium
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from test_vector_env import assert_same

from advantage_updating import (
    LinearQuadratic,
    LinearQuadraticEnv,
    LinearQuadraticVectorEnv,
    LQREnv,
    LQRVectorEnv,
)

# A random 3-state, 2-input system with short episodes (8 steps), a tight bound and noise,
# so that a 40-step run sees truncations, terminations and the resets after both.
KW: dict[str, Any] = dict(
    system="random",
    n_states=3,
    n_actions=2,
    system_seed=4,
    dt=0.25,
    gamma=0.9,
    reward_noise_std=0.3,
    episode_time=2.0,
    x_bound=1.6,
)
MODES = [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED]


def pair(n: int, mode: AutoresetMode, **kw: Any):
    kw = {**KW, **kw}
    fast = LinearQuadraticVectorEnv(n, autoreset_mode=mode, **kw)
    sync = SyncVectorEnv([lambda: LinearQuadraticEnv(**kw) for _ in range(n)], autoreset_mode=mode)
    return fast, sync


def run_side_by_side(fast, sync, steps: int, seed: Any, rng_seed: int = 0) -> dict[str, int]:
    """Steps both with the same random actions (biased, partly outside the box)."""
    rng = np.random.default_rng(rng_seed)
    n, m = sync.num_envs, sync.single_action_space.shape[0]
    assert_same(fast.reset(seed=seed), sync.reset(seed=seed), "reset")
    counts = {"terminated": 0, "truncated": 0}
    for t in range(steps):
        actions = rng.uniform(-1.2, 2.0, size=(n, m)).astype(np.float32)
        out_fast, out_sync = fast.step(actions), sync.step(actions)
        assert_same(out_fast, out_sync, f"step {t}")
        _, _, terminated, truncated, _ = out_sync
        counts["terminated"] += int(terminated.sum())
        counts["truncated"] += int(truncated.sum())
        done = terminated | truncated
        if sync.autoreset_mode == AutoresetMode.DISABLED and done.any():
            assert_same(
                fast.reset(options={"reset_mask": done.copy()}),
                sync.reset(options={"reset_mask": done.copy()}),
                f"masked reset {t}",
            )
    return counts


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
def test_vector_env_matches_sync_vector_env(mode: AutoresetMode) -> None:
    fast, sync = pair(5, mode)
    counts = run_side_by_side(fast, sync, steps=40, seed=123)
    assert counts["terminated"] > 0 and counts["truncated"] > 0, counts
    run_side_by_side(fast, sync, steps=12, seed=None, rng_seed=1)
    assert fast.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"] == mode


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
def test_vector_env_seed_lists_and_options_match(mode: AutoresetMode) -> None:
    fast, sync = pair(4, mode)
    assert_same(fast.reset(seed=[5, 9, 2, 7]), sync.reset(seed=[5, 9, 2, 7]))
    assert_same(fast.reset(seed=[None, 8, None, 1]), sync.reset(seed=[None, 8, None, 1]))
    x0 = np.array([0.5, -0.25, 0.1])
    assert_same(fast.reset(options={"x0": x0}), sync.reset(options={"x0": x0}))
    mask = np.array([True, False, True, False])
    assert_same(
        fast.reset(seed=[3, 4, 5, 6], options={"reset_mask": mask, "x0": x0}),
        sync.reset(seed=[3, 4, 5, 6], options={"reset_mask": mask.copy(), "x0": x0}),
    )
    a = np.full((4, 2), 0.1, dtype=np.float64)
    for _ in range(3):
        assert_same(fast.step(a), sync.step(a))


def test_step_limit_matches_a_time_limit() -> None:
    kw = {**KW, "episode_time": None, "x_bound": 50.0}
    fast = LinearQuadraticVectorEnv(3, max_episode_steps=5, **kw)
    sync = gymnasium.make_vec(
        "advantage_updating/LinearQuadratic-v0",
        num_envs=3,
        vectorization_mode="sync",
        max_episode_steps=5,
        **kw,
    )
    run_side_by_side(fast, sync, steps=12, seed=0)


def test_make_and_make_vec() -> None:
    env = gymnasium.make("advantage_updating/LinearQuadratic-v0")
    assert isinstance(env.unwrapped, LinearQuadraticEnv)
    assert env.observation_space.shape == (2,) and env.action_space.shape == (1,)
    vec = gymnasium.make_vec("advantage_updating/LinearQuadratic-v0", num_envs=3, **KW)
    assert isinstance(vec, LinearQuadraticVectorEnv)
    assert vec.observation_space.shape == (3, 3) and vec.action_space.shape == (3, 2)


def test_the_papers_preset_is_lqr_env() -> None:
    """The same conventions as LQR-v0: with the paper's system it is LQREnv (to rounding:
    the reward is computed as a quadratic form instead of eq. 18's completed square)."""
    kw = dict(dt=0.1, gamma=0.9, reward_noise_std=0.2, episode_time=3.0)
    ours, lqr = LinearQuadraticEnv("paper", **kw), LQREnv(**kw)
    assert ours.max_episode_steps == lqr.max_episode_steps
    assert ours.x_bound == pytest.approx(lqr.x_bound, rel=1e-12)
    assert ours.step_discount == lqr.step_discount
    (o1, i1), (o2, i2) = ours.reset(seed=3), lqr.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(0)
    done = False
    while not done:
        u = rng.uniform(-1.5, 1.5, size=1).astype(np.float32)
        o1, r1, te1, tr1, i1 = ours.step(u)
        o2, r2, te2, tr2, i2 = lqr.step(u)
        np.testing.assert_allclose(i1["x"], [i2["x"]], rtol=1e-14)
        assert r1 == pytest.approx(r2, rel=1e-12, abs=1e-15)
        assert (te1, tr1) == (te2, tr2)
        done = te1 or tr1
    assert tr1


def test_step_is_the_exact_model_with_clipped_actions() -> None:
    env = LinearQuadraticEnv(**{**KW, "reward_noise_std": 0.0, "x_bound": 100.0})
    s = env.system
    _, info = env.reset(seed=0)
    x = info["x"]
    u = np.array([2.0, -0.3], dtype=np.float32)
    obs, reward, _, _, info = env.step(u)
    clipped = np.array([1.0, np.float32(-0.3)])
    x_next, r = s.step(x, clipped)
    np.testing.assert_array_equal(info["x"], x_next)
    assert reward == r
    np.testing.assert_array_equal(obs, x_next.astype(np.float32))


def test_default_bound_holds_a_time_limited_episode() -> None:
    env = LinearQuadraticEnv("double_integrator", dt=0.1, episode_time=5.0)
    env.reset(seed=0, options={"x0": [1.0, 1.0]})
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(np.ones(1, dtype=np.float32))
        assert not terminated and env.observation_space.contains(obs)
        done = truncated


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"system": "paper"},
        {"system": "random", "n_states": 4, "n_actions": 2, "system_seed": 1, "x_bound": 20.0},
        {"reward_noise_std": 0.1, "render_mode": "rgb_array"},
    ],
)
def test_gymnasium_and_sb3_checkers_are_clean(kw: dict[str, Any]) -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gymnasium.make("advantage_updating/LinearQuadratic-v0", **kw)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=False)
        sb3_check_env(LinearQuadraticEnv(**kw), warn=True)
    assert [str(w.message) for w in caught] == []


def test_render_draws_each_coordinate() -> None:
    env = LinearQuadraticEnv(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame is not None and frame.shape == (128, 256, 3) and frame.dtype == np.uint8
    vec = LinearQuadraticVectorEnv(2, render_mode="rgb_array")
    vec.reset(seed=0)
    assert all(f is not None and f.shape == (128, 256, 3) for f in vec.render())


def test_system_argument() -> None:
    s = LinearQuadratic.preset("double_integrator", dt=0.05, gamma=0.8)
    env = LinearQuadraticEnv(s)
    assert env.system == s and env.dt == 0.05 and env.gamma == 0.8
    np.testing.assert_array_equal(env.system.K, s.K)
    with pytest.raises(ValueError, match="dt cannot be given with a LinearQuadratic"):
        LinearQuadraticEnv(s, dt=0.1)
    with pytest.raises(ValueError, match="unknown system 'cartpole'"):
        LinearQuadraticEnv("cartpole")
    with pytest.raises(ValueError, match="needs n_states and n_actions"):
        LinearQuadraticEnv("random", n_states=2)
    with pytest.raises(ValueError, match="for system='random'"):
        LinearQuadraticEnv("paper", n_states=2)
    with pytest.raises(TypeError, match="system must be a LinearQuadratic"):
        LinearQuadraticEnv(3)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="dt must be > 0"):
        LinearQuadraticEnv(dt=0.0)
    with pytest.raises(ValueError, match="x_bound"):
        # dx/dt = x + u, for 100 seconds: no float32 box holds the reachable states.
        LinearQuadraticEnv(LinearQuadratic(1.0, 1.0, 1.0, 1.0, dt=0.1), episode_time=100.0)
    assert pickle.loads(pickle.dumps(s)) == s


def test_pickle_and_deepcopy_continue_exactly() -> None:
    import copy

    env = LinearQuadraticEnv(**KW)
    env.reset(seed=1)
    env.step(np.array([0.3, -0.2], dtype=np.float32))
    for make_twin in (lambda e: pickle.loads(pickle.dumps(e)), copy.deepcopy):
        twin = make_twin(env)
        a = np.array([0.1, 0.4], dtype=np.float32)
        assert_same(twin.step(a), env.step(a))
        assert_same(twin.reset(), env.reset())


def test_bad_input_is_a_clear_error() -> None:
    env = LinearQuadraticEnv(**KW)
    with pytest.raises(ResetNeeded):
        env.step(np.zeros(2))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(2,\)"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match=r"options\['x0'\] must have shape \(3,\)"):
        env.reset(options={"x0": [0.0, 0.0]})
    with pytest.raises(ValueError, match="x_bound"):
        env.reset(options={"x0": [0.0, 5.0, 0.0]})
    vec = LinearQuadraticVectorEnv(2, **KW)
    with pytest.raises(ResetNeeded):
        vec.step(np.zeros((2, 2)))
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 2\)"):
        vec.step(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="actions must be finite"):
        vec.step(np.full((2, 2), np.inf))
    with pytest.raises(ValueError, match="x_bound"):
        vec.reset(options={"x0": [0.0, 5.0, 0.0]})


# -- stable-baselines3 trains on it ------------------------------------------------------

X0S = [np.array(v) for v in ([0.8, 0.0], [-0.5, 0.5], [0.3, -0.8], [-0.6, -0.4])]


def return_ratios(act) -> np.ndarray:
    """The discounted return of controller ``act`` over one 4-second episode of the double
    integrator from each x0, divided by that of pi* = clip(-Kx) over the same episode."""
    env = LinearQuadraticEnv("double_integrator", dt=0.1, episode_time=4.0)
    k = env.system.K

    def run(policy, x0) -> float:
        obs, _ = env.reset(seed=0, options={"x0": x0})
        ret, disc, done = 0.0, 1.0, False
        while not done:
            obs, r, terminated, truncated, _ = env.step(policy(obs))
            ret += disc * r
            disc *= env.step_discount
            done = terminated or truncated
        return ret

    optimal = np.array([run(lambda o: np.clip(-k @ o, -1, 1).astype(np.float32), x) for x in X0S])
    return np.array([run(act, x) for x in X0S]) / optimal


def check_learned(act) -> None:
    ratios = return_ratios(act)
    # SAC after 2,500-4,000 steps, seeds 0-2: ratios 1.00-1.65, means 1.05-1.31; u = 0 gives
    # 2.1-12.7 (mean 6.9), pushing the wrong way more.
    assert np.all(ratios < 1.7) and ratios.mean() < 1.35, ratios


def test_the_learning_check_rejects_doing_nothing_and_accepts_pi_star() -> None:
    k = LinearQuadratic.preset("double_integrator", dt=0.1).K
    check_learned(lambda o: np.clip(-k @ o, -1, 1).astype(np.float32))
    with pytest.raises(AssertionError):
        check_learned(lambda o: np.zeros(1, dtype=np.float32))
    with pytest.raises(AssertionError):
        check_learned(lambda o: np.clip(0.5 * k @ o, -1, 1).astype(np.float32))


def test_sac_learns_the_double_integrator() -> None:
    torch = pytest.importorskip("torch")
    from stable_baselines3 import SAC

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        env = LinearQuadraticEnv("double_integrator", dt=0.1, episode_time=4.0)
        model = SAC(
            "MlpPolicy",
            env,
            gamma=env.step_discount,
            learning_rate=3e-3,
            learning_starts=200,
            policy_kwargs={"net_arch": [32, 32]},
            seed=0,
        )
        model.learn(3000)
    finally:
        torch.set_num_threads(threads)
    check_learned(lambda o: model.predict(o, deterministic=True)[0])


ENV_KINDS = {
    "LQREnv": lambda: LQREnv(episode_time=0.09),
    "LQRVectorEnv": lambda: LQRVectorEnv(4, episode_time=0.09),
    "LinearQuadraticEnv": lambda: LinearQuadraticEnv(**{**KW, "episode_time": 0.5}),
    "LinearQuadraticVectorEnv": lambda: LinearQuadraticVectorEnv(4, **{**KW, "episode_time": 0.5}),
}


@pytest.mark.parametrize("protocol", range(pickle.HIGHEST_PROTOCOL + 1))
@pytest.mark.parametrize("kind", list(ENV_KINDS))
def test_every_environment_pickles_with_every_protocol_and_continues_exactly(
    kind: str, protocol: int
) -> None:
    env = ENV_KINDS[kind]()
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    shape = env.action_space.shape

    def action() -> np.ndarray:
        return rng.uniform(-1, 1, shape).astype(np.float32)

    vector = hasattr(env, "num_envs")

    def step(e: Any, a: np.ndarray) -> Any:
        out = e.step(a)
        # A single environment is reset by its user after an episode ends.
        return out + e.reset() if not vector and (out[2] or out[3]) else out

    # Past the end of short episodes (3 and 2 steps), so that the state holds finished ones.
    for _ in range(4):
        step(env, action())
    twin = pickle.loads(pickle.dumps(env, protocol=protocol))
    for _ in range(5):
        a = action()
        assert_same(step(twin, a), step(env, a))


def test_a_corrupt_vector_env_state_is_refused_and_changes_nothing() -> None:
    env = LinearQuadraticVectorEnv(3, **KW)
    env.reset(seed=0)
    core = env._core
    x, steps, status, rng, threads = core.__getstate__()
    nan = np.array([np.nan], dtype="<f8").tobytes()
    for bad, match in [
        ((x[:-8], steps, status, rng, threads), "x has .* bytes"),
        ((nan + x[8:], steps, status, rng, threads), "x must be finite"),
        ((np.full(9, 1e9).tobytes(), steps, status, rng, threads), r"\|x\| <= x_bound"),
        ((x, steps, b"\x03" + status[1:], rng, threads), "status must be 0"),
        ((x, steps, status, bytes(32) + rng[32:], threads), "all zeros"),
        ((x, steps, status, rng, 2), "num_threads must be 1"),
    ]:
        with pytest.raises(ValueError, match=match):
            core.__setstate__(bad)
    assert core.__getstate__() == (x, steps, status, rng, threads)


def test_the_vector_env_refuses_masked_actions() -> None:
    # As LQRVectorEnv does: numpy's conversions would drop the mask silently.
    env = LinearQuadraticVectorEnv(3, system="double_integrator", dt=0.1)
    env.reset(seed=0)
    actions = np.ma.masked_array(np.zeros((3, 1)), mask=[[True], [False], [False]])
    with pytest.raises(TypeError, match="actions must not be a masked array"):
        env.step(actions)
