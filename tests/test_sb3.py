"""stable-baselines3: the VecEnv adapter against SB3's own DummyVecEnv, and real training.

The training tests measure the learned deterministic controller against the exact
optimal one: its gain (a least-squares fit of u = -k x on x in [-0.5, 0.5]) must be close
to k1, and its return from several initial states close to the exact return of pi*. A
broken environment cannot pass: with a sign-flipped reward the agent pushes x away
(negative gain), with a frozen state u = 0 is optimal (gain 0), and either way the returns
measured in the environment would miss the closed-form V*.
"""

from __future__ import annotations

import subprocess
import sys
from typing import Any

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from gymnasium.vector import AutoresetMode
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize

from advantage_updating import LQREnv, LQRVectorEnv
from advantage_updating.sb3 import LQRVecEnv, make_vec_env

KW: dict[str, Any] = dict(dt=0.25, gamma=0.9, reward_noise_std=0.3, episode_time=2.0, x_bound=1.6)
MODES = [AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP, AutoresetMode.DISABLED]


def assert_same(a: Any, b: Any, path: str = "") -> None:
    if isinstance(a, list | tuple):
        assert type(a) is type(b) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), f"{path}: {set(a)} != {set(b)}"
        for k in a:
            assert_same(a[k], b[k], f"{path}[{k!r}]")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray), path
        assert (a.dtype, a.shape) == (b.dtype, b.shape), f"{path}: {a.dtype}{a.shape} {b.dtype}"
        np.testing.assert_array_equal(a, b, err_msg=path)
    else:
        assert type(a) is type(b) and a == b, f"{path}: {a!r} != {b!r}"


def without_time(infos: list[dict[str, Any]]) -> list[dict[str, Any]]:
    for info in infos:
        info.get("episode", {}).pop("t", None)  # VecMonitor's wall-clock time
    return infos


def pair(n: int, mode: AutoresetMode) -> tuple[LQRVecEnv, DummyVecEnv]:
    ours = LQRVecEnv(LQRVectorEnv(n, autoreset_mode=mode, **KW))
    dummy = DummyVecEnv([lambda: LQREnv(**KW) for _ in range(n)])
    return ours, dummy


def run_side_by_side(ours: Any, dummy: Any, steps: int, rng_seed: int = 0) -> int:
    rng = np.random.default_rng(rng_seed)
    assert_same(ours.reset(), dummy.reset(), "reset")
    dones = 0
    for t in range(steps):
        actions = rng.uniform(-1.2, 2.0, size=(ours.num_envs, 1)).astype(np.float32)
        obs, rew, done, infos = ours.step(actions)
        obs_d, rew_d, done_d, infos_d = dummy.step(actions)
        assert_same(
            (obs, rew, done, without_time(infos)),
            (obs_d, rew_d, done_d, without_time(infos_d)),
            f"step {t}",
        )
        dones += int(done.sum())
    return dones


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
def test_adapter_matches_dummy_vec_env(mode: AutoresetMode) -> None:
    ours, dummy = pair(5, mode)
    assert ours.observation_space == dummy.observation_space
    assert ours.action_space == dummy.action_space
    ours.seed(17)
    dummy.seed(17)
    steps = run_side_by_side(ours, dummy, steps=40)
    assert steps > 0
    assert_same(ours.reset_infos, dummy.reset_infos)
    assert ours.render_mode is None and ours.metadata == dummy.metadata
    # An unseeded reset continues every stream; options reach the sub-environments.
    run_side_by_side(ours, dummy, steps=10, rng_seed=1)
    ours.set_options({"x0": 0.5})
    dummy.set_options({"x0": 0.5})
    run_side_by_side(ours, dummy, steps=10, rng_seed=2)
    ours.set_options([{"x0": 0.25}, {}, {"x0": -1.0}, {}, {}])
    dummy.set_options([{"x0": 0.25}, {}, {"x0": -1.0}, {}, {}])
    ours.seed(3)
    dummy.seed(3)
    run_side_by_side(ours, dummy, steps=10, rng_seed=3)
    assert_same(ours.reset_infos, dummy.reset_infos)


def test_terminal_observation_and_time_limit_flags() -> None:
    ours, dummy = pair(4, AutoresetMode.SAME_STEP)
    ours.seed(0)
    dummy.seed(0)
    ours.reset()
    dummy.reset()
    kinds = set()
    for _ in range(30):
        a = np.ones((4, 1), dtype=np.float32)
        _, _, done, infos = ours.step(a)
        dummy.step(a)
        for d, info in zip(done, infos, strict=True):
            if d:
                kinds.add(info["TimeLimit.truncated"])
                assert info["terminal_observation"].shape == (1,)
            else:
                assert "terminal_observation" not in info
    assert kinds == {True, False}  # both time limits and real terminations


def test_under_vec_monitor_and_vec_normalize() -> None:
    ours, dummy = pair(4, AutoresetMode.SAME_STEP)
    ours.seed(5)
    dummy.seed(5)
    ours_w = VecNormalize(VecMonitor(ours), gamma=ours.step_discount)
    dummy_w = VecNormalize(VecMonitor(dummy), gamma=ours.step_discount)
    episodes = 0
    assert_same(ours_w.reset(), dummy_w.reset())
    rng = np.random.default_rng(0)
    for _ in range(40):
        a = rng.uniform(-1, 1, size=(4, 1)).astype(np.float32)
        o, r, d, i = ours_w.step(a)
        od, rd, dd, id_ = dummy_w.step(a)
        assert_same((o, r, d, without_time(i)), (od, rd, dd, without_time(id_)))
        episodes += sum("episode" in x for x in i)
    assert episodes > 0
    np.testing.assert_array_equal(ours_w.obs_rms.mean, dummy_w.obs_rms.mean)


def test_vec_env_methods() -> None:
    venv = make_vec_env(3, seed=0, **KW)
    assert venv.get_attr("dt") == [0.25] * 3
    assert venv.get_attr("render_mode", indices=[1]) == [None]
    venv.reset()
    state = venv.env.state
    assert venv.get_attr("state") == list(state)
    assert venv.get_attr("state", indices=2) == [state[2]]
    assert venv.env_is_wrapped(VecMonitor) == [False] * 3
    assert venv.env_method("render", indices=[0, 1]) == [None, None]  # one per index
    assert venv.has_attr("step_discount")
    with pytest.raises(ValueError, match="render_mode is shared"):
        venv.set_attr("render_mode", "rgb_array", indices=[0])
    with pytest.raises(IndexError, match="out of range"):
        venv.get_attr("dt", indices=[3])
    assert venv.get_attr("state", indices=[-1]) == [state[2]]
    with pytest.raises(TypeError, match="LQRVectorEnv"):
        LQRVecEnv(LQREnv())  # type: ignore[arg-type]
    venv.set_options({"bogus": 1})
    with pytest.raises(ValueError, match="unknown reset options"):
        venv.reset()
    with pytest.raises(ValueError, match="finite"):
        venv.step(np.full((3, 1), np.nan, dtype=np.float32))
    rendering = make_vec_env(2, render_mode="rgb_array", **KW)
    rendering.reset()
    frames = rendering.get_images()
    assert len(frames) == 2 and frames[0].shape == (64, 256, 3)
    assert rendering.render().ndim == 3  # SB3 tiles the frames


def test_stable_baselines3_is_imported_only_by_the_adapter() -> None:
    code = (
        "import sys, gymnasium, advantage_updating; "
        "gymnasium.make_vec('advantage_updating/LQR-v0', num_envs=2); "
        "assert 'stable_baselines3' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


# -- training -----------------------------------------------------------------------------

DT, EPISODE_TIME = 0.1, 3.0


def learned_gain(model: BaseAlgorithm) -> tuple[float, float]:
    """(k, worst residual) of the least-squares fit u = -k x of the deterministic policy."""
    x = np.linspace(-0.5, 0.5, 21, dtype=np.float32)[:, None]
    u, _ = model.predict(x, deterministic=True)
    k = -float(x[:, 0] @ u[:, 0] / (x[:, 0] @ x[:, 0]))
    return k, float(np.abs(u[:, 0] + k * x[:, 0]).max())


def returns_against_optimal(model: BaseAlgorithm) -> np.ndarray:
    """Return of the learned controller over one episode from each x0, divided by the
    exact return of pi* over the same steps: V*(x0) - g^N V*(x_N), x_N = (1 - dt k1)^N x0
    (V* satisfies the Bellman equation along pi*)."""
    env = LQREnv(dt=DT, episode_time=EPISODE_TIME)
    sol, g, n = env.solution, env.step_discount, env.max_episode_steps
    assert n is not None
    ratios = []
    for x0 in (-0.8, -0.4, 0.3, 0.6):
        obs, _ = env.reset(seed=0, options={"x0": x0})
        ret, disc, done = 0.0, 1.0, False
        while not done:
            u, _ = model.predict(obs, deterministic=True)
            obs, r, terminated, truncated, _ = env.step(u)
            ret += disc * r
            disc *= g
            done = terminated or truncated
        x_n = (1.0 - DT * sol.k1) ** n * x0
        ratios.append(ret / (sol.value(x0) - g**n * sol.value(x_n)))
    return np.array(ratios)


def check_learned(model: BaseAlgorithm) -> None:
    k1 = LQREnv(dt=DT).solution.k1
    k, residual = learned_gain(model)
    # Over seeds 0-2 the gains were within 0.1 of k1 (SAC 0.83-0.89, PPO 0.89-1.0, k1 =
    # 0.905); a broken env gives a gain near 0 or negative.
    assert abs(k - k1) < 0.2, (k, k1)
    assert residual < 0.2, residual  # the controller is close to linear on [-0.5, 0.5]
    ratios = returns_against_optimal(model)
    # Returns are costs here (negative). Over seeds 0-2 the ratios were 0.999-1.13 (below
    # 1 is possible: pi* is optimal for the infinite horizon, not for one truncated
    # episode); a sign-flipped reward or a frozen state gives ratios of several.
    assert np.all(ratios > 0.98) and np.all(ratios < 1.2), ratios
    assert ratios.mean() < 1.1, ratios


@pytest.mark.usefixtures("torch_one_thread")
def test_sac_learns_the_optimal_controller_on_lqr_env() -> None:
    env = LQREnv(dt=DT, episode_time=EPISODE_TIME)
    model = SAC(
        "MlpPolicy",
        env,
        gamma=env.step_discount,
        learning_rate=3e-3,
        learning_starts=200,
        policy_kwargs={"net_arch": [32, 32]},
        seed=0,
    )
    model.learn(6000)
    check_learned(model)


@pytest.mark.usefixtures("torch_one_thread")
def test_ppo_learns_the_optimal_controller_on_the_vector_adapter() -> None:
    venv = make_vec_env(16, seed=0, dt=DT, episode_time=EPISODE_TIME)
    model = PPO(
        "MlpPolicy",
        venv,
        gamma=venv.step_discount,
        n_steps=64,
        batch_size=256,
        learning_rate=3e-3,
        policy_kwargs={"net_arch": [32, 32]},
        seed=0,
    )
    model.learn(60_000)
    check_learned(model)


class _Linear:
    """A stand-in with SB3's predict(): the linear controller u = clip(-k x)."""

    def __init__(self, k: float) -> None:
        self.k = k

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        return np.clip(-self.k * np.asarray(obs, dtype=np.float32), -1.0, 1.0), None


@pytest.mark.parametrize(
    "k",
    [
        0.0,  # what a frozen state teaches: u = 0 costs least
        -1.0,  # what a sign-flipped reward teaches: push x away
        0.5,  # a controller that learned only half the gain
        3.0,  # far too aggressive
    ],
)
def test_the_learning_checks_reject_what_a_broken_env_teaches(k: float) -> None:
    with pytest.raises(AssertionError):
        check_learned(_Linear(k))  # type: ignore[arg-type]


def test_the_learning_checks_accept_pi_star() -> None:
    check_learned(_Linear(LQREnv(dt=DT).solution.k1))  # type: ignore[arg-type]
