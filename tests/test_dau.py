"""Deep advantage updating (advantage_updating.sb3.DAU) and the TimeStep wrapper.

The learning tests train DAU on LQR-v0 at dt = 0.1 and dt = 0.01 with one set of
hyperparameters and the same budget of physical time, and measure the learned
deterministic controller against the exact optimal gain k1 (a least-squares fit of
u = -k x on x in [-0.5, 0.5], as tests/test_sb3.py does) and the learned V and A against
the exact k2 and k3 (eq. 20-23). A broken update cannot pass: the test runs one (the
per-step discount taken for the per-second one, a classic mistake, whose optimal gain is
far from k1) and requires it to fail the same check.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv

from advantage_updating import LQREnv, LQRSolution
from advantage_updating.dau import OrnsteinUhlenbeckNoise
from advantage_updating.sb3 import DAU, make_vec_env
from advantage_updating.wrappers import TimeStep

EPISODE_TIME = 3.0


pytestmark = pytest.mark.usefixtures("torch_one_thread")


def small(**kw: Any) -> dict[str, Any]:
    """Small networks and batches: what the tests can afford."""
    base: dict[str, Any] = dict(batch_size=64, policy_kwargs={"net_arch": [32, 32]}, seed=0)
    base.update(kw)
    return base


def fast(**kw: Any) -> dict[str, Any]:
    """:func:`small`, with 10 updates per second and 10 steps before learning, for the
    tests that check behaviour, not learning."""
    return small(**{"updates_per_second": 10.0, "learning_starts": 10, **kw})


def gain(model: Any) -> float:
    x = np.linspace(-0.5, 0.5, 21, dtype=np.float32)[:, None]
    u, _ = model.predict(x, deterministic=True)
    return -float(x[:, 0] @ u[:, 0] / (x[:, 0] @ x[:, 0]))


def critic_coefficients(model: DAU) -> tuple[float, float]:
    """(k2_hat, k3_hat): least-squares fits of V(x) - V(0) = -k2 x^2 and of the normalized
    A(0, u) = -k3 u^2 (at x = 0, pi*(0) = 0 and A*(0, u) = -k3 u^2)."""
    s = torch.linspace(-0.5, 0.5, 21)[:, None]
    zeros = torch.zeros_like(s)
    with torch.no_grad():
        v = model.critic.value(s)[:, 0].numpy()
        a = (model.critic.advantage(zeros, s) - model.critic.advantage(zeros, zeros))[:, 0]
    x2 = s[:, 0].numpy() ** 2
    k2 = -float((v - v[10]) @ x2 / (x2 @ x2))
    k3 = -float(a.numpy() @ x2 / (x2 @ x2))
    return k2, k3


# -- learning ---------------------------------------------------------------------------

BUDGET = 60.0  # seconds of physical time, at every dt


def train_lqr(dt: float, model_cls: type[DAU] = DAU) -> DAU:
    env = LQREnv(dt=dt, gamma=0.9, episode_time=EPISODE_TIME)
    model = model_cls("MlpPolicy", env, gamma=0.9, learning_rate=lambda p: 0.3 * p, **small())
    return model.learn(round(BUDGET / dt))


def check_learned(model: DAU, sol: LQRSolution) -> None:
    k = gain(model)
    assert abs(k - sol.k1) < 0.1 * sol.k1, (k, sol.k1)
    k2, k3 = critic_coefficients(model)
    assert abs(k2 - sol.k2) < 0.15 * sol.k2, (k2, sol.k2)
    assert abs(k3 - sol.k3) < 0.15 * sol.k3, (k3, sol.k3)


@pytest.mark.parametrize("dt", [0.1, 0.01])
def test_dau_learns_the_optimal_controller_at_every_dt(dt: float) -> None:
    # One set of hyperparameters, 60 s of physical time at both dt (600 and 6000 steps,
    # 3000 gradient steps each). With the actor as fast as the critic, the gains were
    # within 2.1% of k1 over seeds 0-2 at dt = 0.1 (0.886-0.912, k1 = 0.905) and within
    # 3.5% over seeds 0-1 at dt = 0.01 (0.928-0.978, k1 = 0.944); that actor saturated
    # for good in 2 of 8 runs of the larger `deep` experiment, hence the default actor
    # rate of 1/5 of the critic's, with which seed 0 passes here at both dt.
    model = train_lqr(dt)
    assert model.dt == dt and model.step_discount == pytest.approx(0.9**dt)
    check_learned(model, LQRSolution(dt, 0.9))


class _PerStepDiscount(DAU):
    """A broken DAU: discounts each step by gamma instead of gamma**dt."""

    @property
    def step_discount(self) -> float:
        return float(self.gamma)


def test_a_broken_update_fails_the_learning_check() -> None:
    dt = 0.1
    model = train_lqr(dt, _PerStepDiscount)
    # It learns the optimum for a discount of 0.9 per step, 0.9**10 per second: k1 = 0.60.
    assert abs(gain(model) - LQRSolution(0.1, 0.9**10).k1) < 0.1
    with pytest.raises(AssertionError):
        check_learned(model, LQRSolution(dt, 0.9))


def _discrete_lqr(dt: float) -> gym.Env[Any, Any]:
    class ThreeActions(gym.ActionWrapper[Any, Any, Any]):
        def __init__(self, env: gym.Env[Any, Any]) -> None:
            super().__init__(env)
            self.action_space = gym.spaces.Discrete(3)

        def action(self, action: Any) -> np.ndarray:
            return np.array([float(action) - 1.0], dtype=np.float32)  # {-1, 0, 1}

    return ThreeActions(LQREnv(dt=dt, episode_time=EPISODE_TIME))


def test_discrete_actions_learn_to_push_x_to_zero() -> None:
    model = DAU("MlpPolicy", _discrete_lqr(0.1), learning_rate=0.2, **small())
    assert model.actor is None
    model.learn(300)  # 30 s
    x = np.array([[-0.8], [0.0], [0.8]], dtype=np.float32)
    actions, _ = model.predict(x, deterministic=True)
    assert actions.shape == (3,)
    # u = action - 1. The exact A*(x, u) = -k3 (k1 x + u)^2 (k1 = 0.905, k3 = 1.09) puts
    # the best of u in {-1, 0, 1} at +1 for x = -0.8, 0 at x = 0 and -1 at 0.8, with a gap
    # of 0.48 or more to the second best.
    np.testing.assert_array_equal(actions, [2, 1, 0])
    sol = LQRSolution(0.1, 0.9)
    u = np.array([-1.0, 0.0, 1.0])
    exact = -sol.k3 * (sol.k1 * x + u) ** 2
    exact -= exact.max(axis=1, keepdims=True)
    with torch.no_grad():
        scores = model.critic.advantage(torch.from_numpy(x)).numpy()
    learned = scores - scores.max(axis=1, keepdims=True)
    np.testing.assert_allclose(learned, exact, atol=0.5)


# -- stable-baselines3 behaviour --------------------------------------------------------


def test_save_and_load_give_the_same_predictions(tmp_path: Path) -> None:
    env = LQREnv(dt=0.1, episode_time=EPISODE_TIME)
    model = DAU("MlpPolicy", env, **fast()).learn(100)
    obs = np.linspace(-1, 1, 7, dtype=np.float32)[:, None]
    before, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "dau")
    loaded = DAU.load(tmp_path / "dau", env=env)
    after, _ = loaded.predict(obs, deterministic=True)
    np.testing.assert_array_equal(before, after)
    assert (loaded.dt, loaded.gamma, loaded.train_freq, loaded.gradient_steps) == (
        model.dt,
        model.gamma,
        model.train_freq,
        model.gradient_steps,
    )
    for a, b in zip(
        model.critic.optimizer.state_dict()["state"].values(),
        loaded.critic.optimizer.state_dict()["state"].values(),
        strict=True,
    ):
        torch.testing.assert_close(a["exp_avg_sq"], b["exp_avg_sq"])
    # Without an env (prediction only), and it keeps learning with one.
    alone = DAU.load(tmp_path / "dau")
    np.testing.assert_array_equal(alone.predict(obs, deterministic=True)[0], before)
    loaded.learn(50)


def test_predict_is_deterministic() -> None:
    model = DAU("MlpPolicy", LQREnv(dt=0.1), **fast()).learn(50)
    obs = np.array([[0.3]], dtype=np.float32)
    a, _ = model.predict(obs, deterministic=True)
    for deterministic in (True, False):
        np.testing.assert_array_equal(model.predict(obs, deterministic=deterministic)[0], a)
    single, _ = model.predict(obs[0], deterministic=True)  # one observation, not a batch
    assert single.shape == (1,) and single[0] == a[0, 0]


def _parameters(model: DAU) -> list[np.ndarray]:
    return [p.detach().numpy().copy() for p in model.policy.parameters()]


def test_the_same_seed_gives_the_same_results() -> None:
    runs = []
    for seed in (3, 3, 4):
        model = DAU("MlpPolicy", LQREnv(dt=0.1), **fast(seed=seed))
        runs.append(_parameters(model.learn(100)))
    for a, b in zip(runs[0], runs[1], strict=True):
        np.testing.assert_array_equal(a, b)
    assert any(not np.array_equal(a, c) for a, c in zip(runs[0], runs[2], strict=True))


@pytest.mark.parametrize("kind", ["dummy", "lqr_vec_env"])
def test_training_with_several_envs(kind: str) -> None:
    dt = 0.1
    if kind == "dummy":
        venv: Any = DummyVecEnv([lambda: LQREnv(dt=dt, episode_time=1.0) for _ in range(4)])
    else:
        venv = make_vec_env(4, seed=0, dt=dt, episode_time=1.0)
    model = DAU("MlpPolicy", venv, **fast(learning_starts=5))
    assert model.dt == dt and model.n_envs == 4
    model.learn(200)  # 50 steps of each env: five episodes each
    assert model.num_timesteps == 200
    assert model.replay_buffer is not None and model.replay_buffer.pos == 50
    # One noise process per env, each its own.
    noise = model.action_noise
    assert noise is not None
    draws = noise()
    assert draws.shape == (4, 1) and len(set(draws[:, 0].tolist())) == 4


class _Counter(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.calls = {"start": 0, "step": 0, "end": 0, "rollout_end": 0}

    def _on_training_start(self) -> None:
        self.calls["start"] += 1

    def _on_step(self) -> bool:
        self.calls["step"] += 1
        return self.calls["step"] < 40  # stop early: returning False ends learn()

    def _on_rollout_end(self) -> None:
        self.calls["rollout_end"] += 1

    def _on_training_end(self) -> None:
        self.calls["end"] += 1


def test_callbacks_are_called_and_can_stop_training() -> None:
    model = DAU("MlpPolicy", LQREnv(dt=0.1), **fast())
    cb = _Counter()
    model.learn(1000, callback=cb)
    assert cb.calls["start"] == 1 and cb.calls["end"] == 1
    assert cb.calls["step"] == 40 and model.num_timesteps == 40
    assert cb.calls["rollout_end"] >= 30


@pytest.mark.filterwarnings("ignore:rich is experimental")
def test_learn_with_progress_bar_and_logger(tmp_path: Path) -> None:
    pytest.importorskip("rich")
    from stable_baselines3.common.logger import configure

    model = DAU("MlpPolicy", LQREnv(dt=0.1, episode_time=1.0), **fast())
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(60, progress_bar=True, log_interval=1)
    model.logger.close()
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    for key in ("train/critic_loss", "train/actor_loss", "train/learning_rate"):
        assert key in header, header


def test_rates_are_per_second_of_physical_time() -> None:
    for dt, freq, steps in ((0.1, 1, 5), (0.02, 1, 1), (0.004, 5, 1)):
        model = DAU("MlpPolicy", LQREnv(dt=dt), learning_rate=0.2, updates_per_second=50)
        assert (model.train_freq.frequency, model.gradient_steps) == (freq, steps)
        assert model.seconds_per_update == pytest.approx(0.02)
        # Each gradient step: learning_rate * seconds per update.
        assert model.critic.optimizer.param_groups[0]["lr"] == pytest.approx(0.2 * 0.02)
        assert model.actor is not None
        assert model.actor.optimizer.param_groups[0]["lr"] == pytest.approx(0.2 * 0.02 / 5)
        assert model.learning_starts == math.ceil(1.0 / dt)  # one second


def test_integral_and_rate_rewards_learn_alike() -> None:
    class Rate(gym.RewardWrapper[Any, Any]):
        def reward(self, reward: Any) -> float:
            return float(reward) / 0.1

    a = DAU("MlpPolicy", LQREnv(dt=0.1), **fast()).learn(100)
    b = DAU("MlpPolicy", Rate(LQREnv(dt=0.1)), reward="rate", **fast())
    b.learn(100)
    assert a.replay_buffer is not None and b.replay_buffer is not None
    n = a.learning_starts  # before the first update, both act alike
    np.testing.assert_allclose(
        b.replay_buffer.rewards[:n] * 0.1, a.replay_buffer.rewards[:n], rtol=1e-6
    )
    # The same updates up to float32 rounding of reward / dt, which Adam's normalized
    # steps carry on (measured: parameters within 2e-4 after 90 updates).
    for p, q in zip(_parameters(a), _parameters(b), strict=True):
        np.testing.assert_allclose(p, q, atol=2e-3)


def test_dt_comes_from_the_env_or_is_required() -> None:
    assert DAU("MlpPolicy", "Pendulum-v1").dt == 0.05  # PendulumEnv.dt
    assert DAU("MlpPolicy", TimeStep(gym.make("Pendulum-v1"), dt=0.01)).dt == 0.01
    with pytest.raises(ValueError, match="dt is required"):
        DAU("MlpPolicy", "MountainCarContinuous-v0")
    assert DAU("MlpPolicy", "MountainCarContinuous-v0", dt=1.0).dt == 1.0
    model = DAU("MlpPolicy", LQREnv(dt=0.1))
    before = model.env
    with pytest.raises(ValueError, match="not the model's dt"):
        model.set_env(LQREnv(dt=0.01))
    assert model.env is before
    model.set_env(LQREnv(dt=0.1))
    assert model.env is not before


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"gamma": 0.0}, ValueError, "gamma"),
        ({"gamma": 1.5}, ValueError, "gamma"),
        ({"gamma": "0.9"}, TypeError, "gamma"),
        ({"dt": -0.1}, ValueError, "dt"),
        ({"dt": float("nan")}, ValueError, "dt"),
        ({"reward": "per_step"}, ValueError, "reward"),
        ({"train_freq": 0}, ValueError, "train_freq"),
        ({"gradient_steps": -2}, ValueError, r"gradient_steps must be an integer >= -1"),
        ({"gradient_steps": 1.5}, ValueError, "gradient_steps"),
        ({"train_freq": "4"}, ValueError, "train_freq"),
        ({"train_freq": ("1", "episode")}, ValueError, "train_freq"),
        ({"train_freq": (1, "close")}, ValueError, "unit of train_freq"),
        ({"train_freq": (1, "episode")}, ValueError, "gradient_steps=-1"),
        ({"train_freq": (1, "episode"), "gradient_steps": 4}, ValueError, "gradient_steps=-1"),
        ({"learning_starts": -1}, ValueError, r"learning_starts must be an integer >= 0"),
        ({"learning_starts": 1.5}, ValueError, r"learning_starts must be an integer >= 0"),
        ({"batch_size": 0}, ValueError, r"batch_size must be an integer >= 1"),
        ({"buffer_size": 0}, ValueError, r"buffer_size must be an integer >= 1"),
        ({"buffer_size": -5}, ValueError, r"buffer_size must be an integer >= 1"),
        ({"dt": 1e-300}, ValueError, r"dt must be in \[1e-06, 1000\] seconds"),
        ({"dt": 1e300}, ValueError, r"dt must be in \[1e-06, 1000\] seconds"),
        ({"dt": 0.05}, ValueError, r"dt=0.05 is not the env's dt \(0.1\)"),
        ({"updates_per_second": 0.0}, ValueError, "updates_per_second"),
        ({"exploration_time": 0.0}, ValueError, "exploration_time"),
        ({"exploration_std": -1.0}, ValueError, "exploration_std"),
        ({"target_time": float("inf")}, ValueError, "target_time"),
    ],
)
def test_bad_arguments_are_refused(kwargs: dict[str, Any], error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        DAU("MlpPolicy", LQREnv(dt=0.1), **kwargs)


def test_target_network_option() -> None:
    model = DAU("MlpPolicy", LQREnv(dt=0.1), target_time=2.0, **fast())
    assert model.tau == pytest.approx(1 - math.exp(-0.1 / 2.0))
    start = [p.detach().clone() for p in model.value_target.parameters()]
    model.learn(50)
    moved = [p.detach() for p in model.value_target.parameters()]
    current = [p.detach() for p in model.critic.value.parameters()]
    assert any(not torch.equal(a, b) for a, b in zip(start, moved, strict=True))
    assert any(not torch.equal(a, b) for a, b in zip(moved, current, strict=True))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda() -> None:  # pragma: no cover - no GPU in CI
    model = DAU("MlpPolicy", LQREnv(dt=0.1), device="cuda", **fast())
    model.learn(50)
    assert next(model.policy.parameters()).is_cuda


def test_ornstein_uhlenbeck_noise_is_the_same_process_at_every_dt() -> None:
    # Stationary std and correlation after 0.3 s (one correlation time: e^-1) at two dt.
    np.random.seed(0)  # noqa: NPY002 (the noise draws from NumPy's global generator)
    for dt in (0.1, 0.01):
        noise = OrnsteinUhlenbeckNoise(2000, dt, std=0.5, time=0.3)
        lag = round(0.3 / dt)
        draws = np.array([noise() for _ in range(3 * lag)])
        assert draws[0].std() == pytest.approx(0.5, rel=0.05)
        assert draws[-1].std() == pytest.approx(0.5, rel=0.05)
        corr = np.corrcoef(draws[0], draws[lag])[0, 1]
        assert corr == pytest.approx(math.exp(-1.0), abs=0.05)


# -- TimeStep ---------------------------------------------------------------------------


def _rollout(env: gym.Env[Any, Any], actions: np.ndarray, seed: int) -> list[Any]:
    out: list[Any] = []
    obs, _ = env.reset(seed=seed)
    out.append(obs)
    for a in actions:
        obs, r, terminated, truncated, _ = env.step(a)
        out.append((obs, r, terminated, truncated))
        if terminated or truncated:
            break
    return out


def test_time_step_at_the_native_dt_is_the_original_env() -> None:
    rng = np.random.default_rng(0)
    actions = rng.uniform(-2, 2, size=(250, 1)).astype(np.float32)
    original = _rollout(gym.make("Pendulum-v1"), actions, seed=5)
    wrapped = _rollout(TimeStep(gym.make("Pendulum-v1"), dt=0.05), actions, seed=5)
    assert len(original) == len(wrapped) == 201  # reset + 200 steps, then truncated
    np.testing.assert_array_equal(original[0], wrapped[0])
    for (o1, r1, te1, tr1), (o2, r2, te2, tr2) in zip(original[1:], wrapped[1:], strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert (r1, te1, tr1) == (r2, te2, tr2)
    assert original[-1][3] and wrapped[-1][3]


@pytest.mark.filterwarnings("ignore:.*is different from the unwrapped version")
@pytest.mark.filterwarnings("ignore:.*we recommend using a symmetric and normalized space")
@pytest.mark.parametrize("dt", [0.05, 0.01, 0.002])
def test_time_step_keeps_the_episode_length_and_the_reward_per_second(dt: float) -> None:
    env = TimeStep(gym.make("Pendulum-v1"), dt=dt)
    check_env(env, skip_render_check=True)
    assert (env.dt, env.native_dt, env.episode_time) == (dt, 0.05, 10.0)
    assert env.unwrapped.dt == dt  # type: ignore[attr-defined]
    # Hold u = 0 from the same state for a whole episode: the same 10 s of physical time,
    # and a return (reward per second x seconds) converging as dt -> 0, within the Euler
    # integrator's O(dt) error.
    env.reset(seed=0, options={"x_init": 0.5, "y_init": 0.0})
    env.unwrapped.state = np.array([0.5, 0.0])  # type: ignore[attr-defined]
    steps, ret, done = 0, 0.0, False
    while not done:
        _, r, terminated, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
        ret += float(r)
        steps += 1
        done = terminated or truncated
    assert truncated and steps == round(10.0 / dt)
    # Reference: the same swing with a fine step (dt = 1e-4), as a plain loop.
    th_, thdot, fine, ref = 0.5, 0.0, 1e-4, 0.0
    for _ in range(round(10.0 / fine)):
        ref += -((((th_ + np.pi) % (2 * np.pi)) - np.pi) ** 2 + 0.1 * thdot**2) * fine / 0.05
        thdot = np.clip(thdot + 3 * 10.0 / 2 * np.sin(th_) * fine, -8, 8)
        th_ += thdot * fine
    assert ret == pytest.approx(ref, rel=20 * dt)


def test_time_step_refuses_envs_without_a_time_step() -> None:
    with pytest.raises(ValueError, match="no positive time step attribute 'dt'"):
        TimeStep(gym.make("MountainCarContinuous-v0"), dt=0.01)
    with pytest.raises(ValueError, match="dt must be"):
        TimeStep(gym.make("Pendulum-v1"), dt=0.0)
    env = TimeStep(gym.make("CartPole-v1"), dt=0.01, attr="tau")
    assert env.native_dt == 0.02 and env.unwrapped.tau == 0.01  # type: ignore[attr-defined]
    env.reset(seed=0)
    assert env.step(0)[1] == pytest.approx(0.5)  # +1 per 0.02 s: 0.5 per 0.01 s


# -- the deep experiment ----------------------------------------------------------------


def test_the_deep_command_writes_its_tables_plots_and_report(tmp_path: Path) -> None:
    import subprocess
    import sys

    from advantage_updating.experiments import deep

    out = tmp_path / "deep"
    proc = subprocess.run(
        [sys.executable, "-m", "advantage_updating", "deep", "--quick", "--out", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    for name in ("deep.csv", "deep_lqr.png", "deep_lqr_gain.png", "deep.md"):
        assert (out / name).stat().st_size > 0, name
    rows = deep.read_csv(out / "deep.csv")
    specs = deep.runs("quick")
    assert len(rows) == len(specs) * 2  # two measurements per run
    for r in rows:
        sol = LQRSolution(r["dt"], 0.9)
        assert r["k1"] == pytest.approx(sol.k1)
        assert r["time"] == pytest.approx(r["steps"] * r["dt"])
        assert r["return_ratio"] > 0.99  # no controller beats pi*
    md = (out / "deep.md").read_text()
    assert "| 0.03 | 0.935 | DAU |" in md and "### Protocol: defaults" in md
    assert md in proc.stdout


def test_the_sweep_runs_on_a_dask_cluster_as_locally() -> None:
    distributed = pytest.importorskip("distributed")
    from advantage_updating.experiments import deep

    specs = [deep.Run("lqr", "dau", 0.1, 0, 2.0, 1), deep.Run("lqr", "ddpg", 0.1, 0, 2.0, 1)]
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        remote = deep.sweep(specs, executor=client.get_executor())
    assert [(r["algorithm"], r["steps"]) for r in remote] == [("dau", 20), ("ddpg", 20)]
    local = deep.sweep(specs, jobs=1)
    # The same numbers (one torch thread per run, seeded), apart from the wall time.
    for r, q in zip(remote, local, strict=True):
        assert {**r, "seconds": 0} == {**q, "seconds": 0}


def test_the_readme_example_runs_as_written() -> None:
    readme = Path(__file__).resolve().parents[1] / "README.md"
    if not readme.exists():
        pytest.skip("no README.md next to the tests (an installed-wheel test copy)")
    text = readme.read_text().split("## Deep advantage updating", 1)[1]
    example = text.split("```python\n", 1)[1].split("```", 1)[0]
    scope: dict[str, Any] = {}
    exec(compile(example, "README.md", "exec"), scope)
    model, env = scope["model"], scope["env"]
    assert model.dt == 0.01 and model.num_timesteps == 500
    assert env.episode_time == 10.0 and scope["action"].shape == (1,)


# -- the sb3 extra ------------------------------------------------------------------------


@pytest.mark.parametrize("missing", ["torch", "stable_baselines3"])
@pytest.mark.parametrize(
    ("module", "who"),
    [
        ("advantage_updating.sb3", "advantage_updating.sb3"),
        ("advantage_updating.dau", "advantage_updating.dau (DAU)"),
        ("advantage_updating.envs.sb3", "advantage_updating.sb3"),
    ],
)
def test_without_the_sb3_extra_the_import_names_the_extra(
    missing: str, module: str, who: str
) -> None:
    """Without torch or stable-baselines3 (simulated: sys.modules[name] = None, as Python
    treats a module that cannot be imported), the import fails with one line naming the
    extra to install, not a bare ModuleNotFoundError from deep inside."""
    import subprocess
    import sys

    code = (
        f"import sys; sys.modules[{missing!r}] = None\n"
        "try:\n"
        f"    import {module}\n"
        "except ModuleNotFoundError as e:\n"
        "    print(e)\n"
        "    print(e.name)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.splitlines()
    assert out == [
        f"{who} needs {missing}, from the 'sb3' extra: pip install \"advantage-updating[sb3]\"",
        missing,
    ]


# -- the dt of a saved model --------------------------------------------------------------


def test_load_keeps_the_models_dt(tmp_path: Path) -> None:
    """A model's rates are set for its dt: load refuses a dt= override other than it and
    an env of another dt (as set_env does), naming both, and accepts the same dt."""
    model = DAU("MlpPolicy", LQREnv(dt=0.1), **fast())
    model.save(tmp_path / "dau")
    with pytest.raises(ValueError, match=r"dt=0.05 is not the saved model's dt \(0.1\)"):
        DAU.load(tmp_path / "dau", dt=0.05)
    with pytest.raises(ValueError, match=r"the env's dt \(0.05\) is not the saved model's dt"):
        DAU.load(tmp_path / "dau", env=LQREnv(dt=0.05))
    assert DAU.load(tmp_path / "dau", dt=0.1, env=LQREnv(dt=0.1)).dt == 0.1
    with pytest.raises(ValueError, match="gradient_steps must be an integer >= -1"):
        DAU.load(tmp_path / "dau", gradient_steps=-3)
