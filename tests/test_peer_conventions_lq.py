"""The n-dimensional vector env and DAU against their peers' own suites.

Part one runs the cases of gymnasium's ``tests/vector/`` and stable-baselines3's
``tests/test_vec_envs.py`` that ``tests/test_peer_conventions.py`` runs over the 1-D env,
here over :class:`LinearQuadraticVectorEnv` and its SB3 adapter, beside the references
(``SyncVectorEnv`` and ``DummyVecEnv`` over :class:`LinearQuadraticEnv`), with the same
assertions. Part two runs cases of stable-baselines3 2.9's algorithm tests
(``test_save_load.py``, ``test_predict.py``, ``test_deterministic.py``, ``test_run.py``,
``test_callbacks.py``, ``test_spaces.py``, ``test_train_eval_mode.py``) with DAU beside TD3
and SAC, with tiny networks and few steps. DAU needs a ``dt``: Pendulum-v1 has one (0.05 s);
for SB3's test envs without one, the tests pass ``dt=0.05``. Where DAU differs on purpose
(a ``train_freq`` in episodes needs ``gradient_steps=-1``), the test says so.
"""

from __future__ import annotations

import copy
import functools
import pickle
from collections.abc import Callable
from copy import deepcopy
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.wrappers import TimeAwareObservation
from test_vector_env import assert_same

from advantage_updating import LinearQuadraticEnv, LinearQuadraticVectorEnv

# 8-step episodes of the double integrator and a tight bound: short runs see truncations
# and terminations.
KW: dict[str, Any] = dict(dt=0.25, gamma=0.9, reward_noise_std=0.3, episode_time=2.0, x_bound=1.6)
N = 3
MODES = [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED]


def sync_env(mode: AutoresetMode = AutoresetMode.NEXT_STEP, **kw: Any) -> SyncVectorEnv:
    return SyncVectorEnv(
        [functools.partial(LinearQuadraticEnv, **{**KW, **kw}) for _ in range(N)],
        autoreset_mode=mode,
    )


def fast_env(mode: AutoresetMode = AutoresetMode.NEXT_STEP, **kw: Any) -> LinearQuadraticVectorEnv:
    return LinearQuadraticVectorEnv(N, autoreset_mode=mode, **{**KW, **kw})


GYM_SIDES = {"SyncVectorEnv(LinearQuadraticEnv)": sync_env, "LinearQuadraticVectorEnv": fast_env}
gym_side = pytest.mark.parametrize("make", GYM_SIDES.values(), ids=GYM_SIDES.keys())


def actions(t: int) -> np.ndarray:
    return np.linspace(-1.0, 1.5, N, dtype=np.float32)[:, None] * np.float32((t % 5) - 1.5)


def step_all(env: gymnasium.vector.VectorEnv, steps: int, t0: int = 0) -> list[Any]:
    out = []
    for t in range(t0, t0 + steps):
        o = env.step(actions(t))
        out.append(o)
        done = o[2] | o[3]
        if env.metadata["autoreset_mode"] == AutoresetMode.DISABLED and done.any():
            out.append(env.reset(options={"reset_mask": done.copy()}))
    return out


# -- gymnasium: tests/vector/ ---------------------------------------------------------------


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
def test_steps_match_sync_vector_env(mode: AutoresetMode) -> None:
    """test_vector_env.py::test_autoreset_*: the same observations, rewards, flags and infos
    as SyncVectorEnv in each autoreset mode, episodes ending on the way."""
    sides = []
    for make in GYM_SIDES.values():
        env = make(mode)
        sides.append([env.reset(seed=4), *step_all(env, 30)])
    assert_same(sides[1], sides[0])


@gym_side
def test_partial_reset_keeps_the_other_sub_environments(make: Callable[..., Any]) -> None:
    """test_vector_env.py::test_partial_reset."""
    env = make(AutoresetMode.DISABLED)
    first, _ = env.reset(seed=[0, 1, 2])
    for t in range(3):
        last, *_ = env.step(actions(t))
    obs, info = env.reset(seed=[0, 1, 0], options={"reset_mask": np.array([True, True, False])})
    np.testing.assert_array_equal(obs[:2], first[:2])
    np.testing.assert_array_equal(obs[2], last[2])
    assert info["_x"].tolist() == [True, True, False]


@gym_side
@pytest.mark.parametrize(
    ("mask", "error"),
    [
        (np.array([True]), ValueError),
        (np.array([[True, True, True]]), ValueError),
        (np.array([1, 1, 0]), TypeError),
        ([True, True, False], TypeError),
        (np.zeros(3, dtype=bool), ValueError),
    ],
)
def test_bad_reset_masks_are_refused(
    make: Callable[..., Any], mask: Any, error: type[Exception]
) -> None:
    """test_vector_env.py::test_partial_reset_failure."""
    env = make(AutoresetMode.DISABLED)
    env.reset(seed=0)
    with pytest.raises(error, match="reset_mask"):
        env.reset(options={"reset_mask": mask})


def test_a_partial_first_reset_is_refused_at_the_reset() -> None:
    """test_vector_env.py::test_partial_reset_failure, a documented difference (as for the
    1-D env): SyncVectorEnv fails inside numpy; ours refuses before resetting anything."""
    mask = np.array([True, False, True])
    sync, fast = sync_env(AutoresetMode.DISABLED), fast_env(AutoresetMode.DISABLED)
    with pytest.raises(ValueError, match="same shape"):
        sync.reset(seed=0, options={"reset_mask": mask.copy()})
    with pytest.raises(ValueError, match=r"\[1\] have never been reset"):
        fast.reset(seed=0, options={"reset_mask": mask})
    assert_same(fast.reset(seed=0), sync.reset(seed=0))


@gym_side
def test_random_seeding_basics(make: Callable[..., Any]) -> None:
    """test_vector_env.py::test_random_seeding_basics."""
    env = make()
    env.reset(seed=42)
    assert env.np_random_seed == (42, 43, 44)
    env.reset(seed=None)
    assert env.np_random_seed == (42, 43, 44)
    env.reset(seed=[7, None, 9])
    assert env.np_random_seed == (7, 43, 9)
    assert env.get_attr("np_random_seed") == (7, 43, 9)


@gym_side
def test_call_get_attr_and_set_attr(make: Callable[..., Any]) -> None:
    """test_sync_vector_env.py::test_call_sync_vector_env and ::test_set_attr_sync_vector_env."""
    env = make(render_mode="rgb_array")
    env.reset(seed=0)
    assert env.call("render_mode") == ("rgb_array",) * N
    frames = env.call("render")
    assert isinstance(frames, tuple) and len(frames) == N
    assert not np.array_equal(frames[0], frames[1])
    assert env.call("dt") == (0.25,) * N
    assert_same(env.get_attr("state"), tuple(env.call("get_wrapper_attr", "state")))
    assert env.get_attr("observation_space") == (env.single_observation_space,) * N
    env.set_attr("gravity", [9.81, 3.72, 8.87])
    assert env.get_attr("gravity") == (9.81, 3.72, 8.87)
    env.set_attr("gravity", 1.62)
    assert env.get_attr("gravity") == (1.62,) * N
    assert env.call("has_wrapper_attr", "no_such_attribute") == (False,) * N
    with pytest.raises(ValueError, match="length equal to the number of environments"):
        env.set_attr("gravity", [1.0, 2.0])
    with pytest.raises(AttributeError):
        env.get_attr("no_such_attribute")
    with pytest.raises(AttributeError):
        env.set_attr("dt", 0.1)


@gym_side
def test_calling_reset_resets_each_sub_environment_alone(make: Callable[..., Any]) -> None:
    env = make()
    env.reset(seed=5)
    out = env.call("reset", seed=11, options={"x0": np.array([0.5, -0.25])})
    assert_same(list(out), [LinearQuadraticEnv(**KW).reset(options={"x0": [0.5, -0.25]})] * N)
    assert_same(list(env.call("reset", seed=11)), [LinearQuadraticEnv(**KW).reset(seed=11)] * N)


@gym_side
@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
@pytest.mark.parametrize(
    "clone", [copy.deepcopy, lambda e: pickle.loads(pickle.dumps(e))], ids=["deepcopy", "pickle"]
)
def test_a_copy_continues_bit_for_bit(
    make: Callable[..., Any], mode: AutoresetMode, clone: Callable[[Any], Any]
) -> None:
    env = make(mode)
    env.reset(seed=3)
    step_all(env, 7)
    twin = clone(env)
    assert_same(step_all(twin, 20, t0=7), step_all(env, 20, t0=7))


@pytest.mark.parametrize("dt", [0.25, 0.125])
def test_time_aware_observation_reads_the_step_limit(dt: float) -> None:
    """TimeAwareObservation over LinearQuadratic-v0: spec.max_episode_steps is
    ceil(episode_time / dt), as for LQR-v0."""
    env = TimeAwareObservation(
        gymnasium.make("advantage_updating/LinearQuadratic-v0", **{**KW, "dt": dt}),
        normalize_time=True,
    )
    assert env.max_timesteps == round(2.0 / dt)
    assert LinearQuadraticEnv(**{**KW, "dt": dt}).spec.max_episode_steps == round(2.0 / dt)
    obs, _ = env.reset(seed=0, options={"x0": [0.0, 0.0]})
    times, truncated = [obs[-1]], False
    while not truncated:
        obs, _, terminated, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
        assert not terminated
        times.append(obs[-1])
    assert len(times) == round(2.0 / dt) + 1 and times[0] == 0.0 and times[-1] == 1.0


# -- stable-baselines3: tests/test_vec_envs.py over the adapter ------------------------------

pytest.importorskip("stable_baselines3")

import torch as th  # noqa: E402
from stable_baselines3 import SAC, TD3  # noqa: E402
from stable_baselines3.common.callbacks import (  # noqa: E402
    CallbackList,
    CheckpointCallback,
    EvalCallback,
    EveryNTimesteps,
    StopTrainingOnMaxEpisodes,
)
from stable_baselines3.common.envs import IdentityEnvBox  # noqa: E402
from stable_baselines3.common.noise import NormalActionNoise  # noqa: E402
from stable_baselines3.common.preprocessing import get_flattened_obs_dim  # noqa: E402
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor  # noqa: E402
from stable_baselines3.common.vec_env import (  # noqa: E402
    DummyVecEnv,
    VecEnv,
    VecFrameStack,
    VecNormalize,
)
from torch import nn  # noqa: E402

from advantage_updating.sb3 import DAU, LQRVecEnv, make_vec_env  # noqa: E402


def dummy(mode: AutoresetMode = AutoresetMode.SAME_STEP, **kw: Any) -> DummyVecEnv:
    kw = {**KW, **kw}
    return DummyVecEnv([lambda: LinearQuadraticEnv(**kw) for _ in range(N)])


def adapter(mode: AutoresetMode = AutoresetMode.SAME_STEP, **kw: Any) -> LQRVecEnv:
    return LQRVecEnv(LinearQuadraticVectorEnv(N, autoreset_mode=mode, **{**KW, **kw}))


SB3_SIDES = {
    "DummyVecEnv(LinearQuadraticEnv)": dummy,
    "LQRVecEnv(LinearQuadraticVectorEnv)": adapter,
}
sb3_side = pytest.mark.parametrize("make", SB3_SIDES.values(), ids=SB3_SIDES.keys())


def sb3_steps(venv: VecEnv, steps: int, t0: int = 0) -> list[Any]:
    out = []
    for t in range(t0, t0 + steps):
        obs, reward, done, infos = venv.step(actions(t))
        out.append((obs, reward, done, infos))
    return out


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
def test_the_adapter_matches_dummy_vec_env(mode: AutoresetMode) -> None:
    """The adapter in each autoreset mode of the env gives DummyVecEnv's numbers, with
    reset options and seeds, and the same reset_infos."""
    ours, ref = adapter(mode), dummy()
    for venv in (ours, ref):
        venv.seed(3)
        venv.set_options([{"x0": [0.5, -0.5]}, {}, {}])
    assert_same(ours.reset(), ref.reset())
    assert_same(ours.reset_infos, ref.reset_infos)
    assert_same(sb3_steps(ours, 30), sb3_steps(ref, 30))
    assert_same(ours.reset_infos, ref.reset_infos)


def test_make_vec_env_builds_the_n_dimensional_adapter() -> None:
    venv = make_vec_env(N, seed=3, system="double_integrator", **KW)
    assert isinstance(venv.env, LinearQuadraticVectorEnv)
    assert venv.env.autoreset_mode == AutoresetMode.SAME_STEP
    ref = dummy()
    ref.seed(3)
    assert_same(venv.reset(), ref.reset())
    assert_same(sb3_steps(venv, 20), sb3_steps(ref, 20))
    with pytest.raises(TypeError, match="LinearQuadraticVectorEnv"):
        LQRVecEnv(LinearQuadraticEnv())  # type: ignore[arg-type]


@sb3_side
@pytest.mark.parametrize("wrapper", [None, VecNormalize, VecFrameStack])
def test_custom_calls(make: Callable[..., Any], wrapper: type | None) -> None:
    """test_vec_envs.py::test_vecenv_custom_calls."""
    venv: VecEnv = make(render_mode="rgb_array")
    if wrapper is VecFrameStack:
        venv = VecFrameStack(venv, n_stack=2)
    elif wrapper is VecNormalize:
        venv = VecNormalize(venv)
    venv.seed(0)
    venv.reset()
    np.testing.assert_array_equal(venv.render(mode="rgb_array"), venv.render())
    assert venv.env_method("get_wrapper_attr", "dt") == [0.25] * N
    for i in range(N):
        assert venv.set_attr("current_step", i, indices=i) is None
    assert venv.get_attr("current_step") == [0, 1, 2]
    venv.set_attr("current_step", 12, indices=[0, 1])
    assert venv.get_attr("current_step", indices=[0, 2]) == [12, 2]
    venv.set_attr("current_step", 7, indices=[0, -1])
    assert venv.get_attr("current_step") == [7, 12, 7]
    assert venv.env_method("set_wrapper_attr", "current_step", 5, indices=[1]) == [True]
    assert venv.get_attr("current_step") == [7, 5, 7]
    assert venv.has_attr("step_discount") and not venv.has_attr("no_such_attribute")
    with pytest.raises(AttributeError):
        venv.get_attr("no_such_attribute")
    with pytest.raises(IndexError):
        venv.get_attr("dt", indices=[N])
    venv.close()


def test_env_method_reset_acts_on_the_addressed_only() -> None:
    ours, ref = adapter(render_mode="rgb_array"), dummy(render_mode="rgb_array")
    for venv in (ours, ref):
        venv.seed(3)
        venv.reset()
    assert_same(sb3_steps(ours, 5), sb3_steps(ref, 5))
    x0 = np.array([0.5, 0.25])
    out = ours.env_method("reset", options={"x0": x0}, indices=[0, 1])
    assert_same(out, ref.env_method("reset", options={"x0": x0}, indices=[0, 1]))
    assert_same(ours.get_attr("state"), ref.get_attr("state"))
    assert_same(sb3_steps(ours, 12, t0=5), sb3_steps(ref, 12, t0=5))


@sb3_side
def test_terminal_observation(make: Callable[..., Any]) -> None:
    """test_vec_envs.py::test_vecenv_terminal_obs."""
    venv = make(x_bound=None)
    venv.seed(0)
    prev = venv.reset()
    for t in range(1, 17):
        obs, _, done, infos = venv.step(np.zeros((N, 1), dtype=np.float32))
        assert done.tolist() == [t % 8 == 0] * N
        for i, info in enumerate(infos):
            if done[i]:
                assert info["TimeLimit.truncated"] and info["terminal_observation"].shape == (2,)
            else:
                assert "terminal_observation" not in info
        prev = obs
    assert prev.shape == (N, 2)


@sb3_side
def test_seeding(make: Callable[..., Any]) -> None:
    """test_vec_envs.py::test_vec_seeding."""
    venv = make()
    venv.seed(3)
    first = venv.reset()
    venv.seed(3)
    np.testing.assert_array_equal(venv.reset(), first)
    assert len({tuple(r) for r in first.tolist()}) == N


# -- stable-baselines3's algorithm suites, DAU beside TD3 and SAC ---------------------------


pytestmark = pytest.mark.usefixtures("torch_one_thread")


TINY = dict(net_arch=[8])


def algo(cls: type, env: Any, **kw: Any) -> Any:
    """``cls`` with SB3's tiny test settings; DAU gets a dt where the env has none."""
    kw.setdefault("policy_kwargs", dict(TINY))
    has_dt = env.has_attr("dt") if isinstance(env, VecEnv) else isinstance(env, str)
    has_dt = has_dt or hasattr(getattr(env, "unwrapped", None), "dt")
    if cls is DAU and not has_dt:
        kw.setdefault("dt", 0.05)
    return cls("MlpPolicy", env, **kw)


ALGOS = pytest.mark.parametrize("cls", [DAU, TD3, SAC], ids=["DAU", "TD3", "SAC"])


@ALGOS
def test_save_load(tmp_path: Path, cls: type) -> None:
    """test_save_load.py::test_save_load: parameters and predictions survive save and
    load, set_parameters refuses unknown objects, learning continues after load."""
    env = DummyVecEnv([lambda: IdentityEnvBox(-10, 10)])
    model = algo(cls, env, learning_rate=1e-3, learning_starts=10, batch_size=16)
    model.learn(64)
    env.reset()
    observations = np.concatenate([env.step([env.action_space.sample()])[0] for _ in range(10)])
    params = deepcopy(model.get_parameters())
    bad = deepcopy(params)
    bad["I_should_not_be_a_valid_object"] = "and_I_am_an_invalid_tensor"
    with pytest.raises(ValueError):
        model.set_parameters(bad, exact_match=True)
    actions_before, _ = model.predict(observations, deterministic=True)
    model.save(tmp_path / "test_save.zip")
    loaded = cls.load(str(tmp_path / "test_save.zip"), env=env, device="cpu")
    for name, p in loaded.get_parameters().items():
        if "optim" not in name:
            for key in params[name]:
                assert th.allclose(params[name][key], p[key])
    assert np.allclose(actions_before, loaded.predict(observations, deterministic=True)[0], 1e-4)
    loaded.learn(32)


@ALGOS
def test_load_with_the_same_policy_kwargs(tmp_path: Path, cls: type) -> None:
    """SB3's load accepts policy_kwargs equal to the saved ones (and refuses others). DAU
    and TD3 save those given (SAC adds its use_sde)."""
    model = algo(cls, "Pendulum-v1", learning_starts=10, batch_size=16)
    if cls is not SAC:
        assert model.policy_kwargs == TINY
    model.save(tmp_path / "m.zip")
    cls.load(tmp_path / "m.zip", policy_kwargs=dict(model.policy_kwargs))
    with pytest.raises(ValueError, match="policy"):
        cls.load(tmp_path / "m.zip", policy_kwargs=dict(net_arch=[4]))


@ALGOS
def test_predict(cls: type) -> None:
    """test_predict.py::test_predict: the shapes predict detects."""
    model = algo(cls, "Pendulum-v1")
    env = gymnasium.make("Pendulum-v1")
    vec_env = DummyVecEnv([lambda: gymnasium.make("Pendulum-v1")] * 2)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs)
    assert isinstance(action, np.ndarray) and action.shape == env.action_space.shape
    assert env.action_space.contains(action)
    vec_obs = vec_env.reset()
    action, _ = model.predict(vec_obs)
    assert action.shape[0] == vec_obs.shape[0]


@ALGOS
def test_deterministic_training_common(cls: type) -> None:
    """test_deterministic.py::test_deterministic_training_common (200 steps, not 500)."""
    results: list[list[Any]] = [[], []]
    for i in range(2):
        kw = dict(
            action_noise=NormalActionNoise(np.zeros(1), 0.1 * np.ones(1)),
            learning_starts=100,
            train_freq=4,
            seed=0,
        )
        model = algo(cls, "Pendulum-v1", **kw)
        model.learn(200)
        env = model.get_env()
        obs = env.reset()
        for _ in range(20):
            action, _ = model.predict(obs, deterministic=False)
            obs, reward, _, _ = env.step(action)
            results[i].append((action, reward))
    assert sum(a for a, _ in results[0]) == sum(a for a, _ in results[1])
    assert sum(r for _, r in results[0]) == sum(r for _, r in results[1])


@ALGOS
@pytest.mark.parametrize("train_freq", [4, (4, "step"), (1, "episode")])
def test_train_freq(tmp_path: Path, cls: type, train_freq: Any) -> None:
    """test_run.py::test_train_freq. DAU differs on purpose for a train_freq in episodes:
    it needs gradient_steps=-1 (one update per transition) or 0, since a fixed number of
    updates per episode would tie its per-second rates to the episodes' lengths; with
    gradient_steps=-1 the case runs as the reference's."""
    kw: dict[str, Any] = dict(learning_starts=100, buffer_size=10000, train_freq=train_freq)
    if cls is DAU and isinstance(train_freq, tuple) and train_freq[1] == "episode":
        with pytest.raises(ValueError, match="gradient_steps=-1"):
            algo(cls, "Pendulum-v1", **kw)
        kw["gradient_steps"] = -1
    env = gymnasium.wrappers.TimeLimit(gymnasium.make("Pendulum-v1"), 50)
    model = algo(cls, env, **kw)
    model.learn(150)
    model.save(tmp_path / "test_save.zip")
    env = model.get_env()
    cls.load(tmp_path / "test_save.zip", env=env).learn(60)
    cls.load(tmp_path / "test_save.zip", train_freq=train_freq, env=env).learn(60)


@ALGOS
@pytest.mark.parametrize("train_freq", ["4", ("1", "episode"), "non_sense", (1, "close")])
def test_train_freq_fail(cls: type, train_freq: Any) -> None:
    """test_run.py::test_train_freq_fail."""
    with pytest.raises(ValueError):
        model = algo(cls, "Pendulum-v1", learning_starts=100, train_freq=train_freq)
        model.learn(250)


@ALGOS
def test_offpolicy_multi_env_gradient_steps(cls: type) -> None:
    """test_run.py::test_offpolicy_multi_env: gradient_steps=-1 makes as many updates as
    transitions collected."""
    env = DummyVecEnv([lambda: gymnasium.wrappers.TimeLimit(gymnasium.make("Pendulum-v1"), 50)] * 2)
    noise = NormalActionNoise(np.zeros(1), 0.1 * np.ones(1))
    model = algo(cls, env, learning_starts=0, train_freq=3, gradient_steps=-1, action_noise=noise)
    model.learn(total_timesteps=3)
    assert model.logger.name_to_value["train/n_updates"] == 3 * env.num_envs


@ALGOS
def test_callbacks(tmp_path: Path, cls: type) -> None:
    """test_callbacks.py::test_callbacks (the off-policy part)."""
    log = tmp_path / "logs"
    model = algo(cls, "Pendulum-v1", train_freq=8, learning_starts=80)
    checkpoint = CheckpointCallback(save_freq=64, save_path=str(log))
    on_event = CheckpointCallback(save_freq=1, save_path=str(log), name_prefix="event")
    event = EveryNTimesteps(n_steps=64, callback=on_event)
    evaluate = EvalCallback(
        gymnasium.make("Pendulum-v1"), eval_freq=64, n_eval_episodes=1, warn=False
    )
    callback = CallbackList([checkpoint, evaluate, event, StopTrainingOnMaxEpisodes(100)])
    model.learn(128, callback=callback)
    assert model.env.observation_space.contains(callback.locals["new_obs"][0])
    assert checkpoint.locals["new_obs"] is callback.locals["new_obs"]
    assert event.num_timesteps == model.num_timesteps and event.n_calls == model.num_timesteps
    model.learn(32, callback=lambda _locals, _globals: True)
    assert any(log.glob("event_*_steps.zip"))


class DummyEnv(gymnasium.Env[Any, Any]):
    """test_spaces.py's DummyEnv."""

    def __init__(self, observation_space: Any, action_space: Any) -> None:
        self.observation_space, self.action_space = observation_space, action_space

    def step(self, action: Any) -> Any:
        return self.observation_space.sample(), 0.0, False, False, {}

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> Any:
        if seed is not None:
            super().reset(seed=seed)
        return self.observation_space.sample(), {}


BOX32 = gymnasium.spaces.Box(-1, 1, (2,), np.float32)
BOX64 = gymnasium.spaces.Box(-1, 1, (2,), np.float64)


@ALGOS
def test_multidimensional_action_space(cls: type) -> None:
    """test_spaces.py::test_action_spaces with DummyMultidimensionalAction: a Box of shape
    (2, 2) (DAU's default exploration noise takes the action's shape)."""
    env = DummyEnv(BOX32, gymnasium.spaces.Box(-1, 1, (2, 2), np.float32))
    model = algo(cls, env, learning_starts=2, train_freq=32)
    model.learn(64)
    assert model.predict(env.reset()[0])[0].shape == (2, 2)


@ALGOS
@pytest.mark.parametrize("action_space", [BOX32, BOX64], ids=["float32", "float64"])
def test_float64_action_space(cls: type, action_space: Any) -> None:
    """test_spaces.py::test_float64_action_space (Box observations)."""
    env = gymnasium.wrappers.TimeLimit(DummyEnv(BOX64, action_space), max_episode_steps=200)
    model = algo(cls, env, learning_starts=60, policy_kwargs=dict(net_arch=[12]))
    model.learn(64)
    action, _ = model.predict(env.reset()[0], deterministic=False)
    assert action.dtype == env.action_space.dtype


class FlattenBatchNormDropoutExtractor(BaseFeaturesExtractor):
    """test_train_eval_mode.py's extractor: flatten, batch norm, dropout."""

    def __init__(self, observation_space: gymnasium.Space) -> None:
        super().__init__(observation_space, get_flattened_obs_dim(observation_space))
        self.flatten = nn.Flatten()
        self.batch_norm = nn.BatchNorm1d(self._features_dim)
        self.dropout = nn.Dropout(0.5)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return self.dropout(self.batch_norm(self.flatten(observations)))


BN = dict(net_arch=[16, 16], features_extractor_class=FlattenBatchNormDropoutExtractor)


def bn_stats(model: Any) -> list[th.Tensor]:
    """(bias, running mean) of each batch norm: TD3's critic and critic target, DAU's V and
    V's target (test_train_eval_mode.py::clone_td3_batch_norm_stats)."""
    if isinstance(model, DAU):
        nets = [model.critic.value, model.value_target]
    else:
        nets = [model.critic, model.critic_target]
    out = []
    for net in nets:
        bn = net.features_extractor.batch_norm
        out += [bn.bias.clone(), bn.running_mean.clone()]
    return out


@pytest.mark.parametrize("cls", [DAU, TD3], ids=["DAU", "TD3"])
def test_train_with_batch_norm(cls: type) -> None:
    """test_train_eval_mode.py::test_td3_train_with_batch_norm: training moves the
    critic's (V's) batch norm; its target keeps its parameters (tau = 0; DAU: a target time
    so long that tau < 1e-9) but receives the running statistics."""
    kw: dict[str, Any] = dict(learning_starts=0, seed=1, policy_kwargs=BN, batch_size=32)
    kw.update(target_time=1e9) if cls is DAU else kw.update(tau=0)
    model = algo(cls, "Pendulum-v1", **kw)
    bias, mean, target_bias, _ = bn_stats(model)
    model.learn(100)
    bias2, mean2, target_bias2, target_mean2 = bn_stats(model)
    assert ~th.isclose(bias, bias2).all() and ~th.isclose(mean, mean2).all()
    assert th.isclose(target_bias, target_bias2).all()
    assert th.isclose(mean2, target_mean2).all()


@pytest.mark.parametrize("cls", [DAU, TD3], ids=["DAU", "TD3"])
def test_offpolicy_collect_rollout_batch_norm(cls: type) -> None:
    """test_train_eval_mode.py::test_offpolicy_collect_rollout_batch_norm: gradient_steps=0
    collects without training, and collecting leaves the batch norms alone."""
    kw = dict(learning_starts=10, seed=1, gradient_steps=0, train_freq=1, policy_kwargs=BN)
    model = algo(cls, "Pendulum-v1", **kw)
    before = bn_stats(model)
    model.learn(100)
    assert model.num_timesteps == 100
    for a, b in zip(before, bn_stats(model), strict=True):
        assert th.isclose(a, b).all()


@pytest.mark.parametrize("cls", [DAU, TD3], ids=["DAU", "TD3"])
def test_predict_with_dropout_batch_norm(cls: type) -> None:
    """test_train_eval_mode.py::test_predict_with_dropout_batch_norm."""
    model = algo(cls, "Pendulum-v1", learning_starts=0, seed=1, policy_kwargs=BN)
    before = bn_stats(model)
    observation = model.get_env().reset()
    first, _ = model.predict(observation, deterministic=True)
    for _ in range(5):
        np.testing.assert_allclose(first, model.predict(observation, deterministic=True)[0])
    for a, b in zip(before, bn_stats(model), strict=True):
        assert th.isclose(a, b).all()
