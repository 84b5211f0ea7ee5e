"""DAU against more of stable-baselines3 2.9's own algorithm tests, beside TD3 (and SAC
where the reference runs only SAC): the cases ``tests/test_peer_conventions_lq.py`` does not
port. From ``test_save_load.py``: the whole of ``test_save_load``, ``test_set_env``,
``test_exclude_include_saved_params``, ``test_save_load_replay_buffer``,
``test_warn_buffer``, ``test_save_load_policy``, ``test_save_load_env_cnn``; from
``test_dict_env.py``: the Dict-observation cases (``MultiInputPolicy``); from
``test_her.py``: ``HerReplayBuffer``; ``test_n_step_replay.py::test_run``;
``test_custom_policy.py``; ``test_predict.py``; ``test_spaces.py``; ``test_cnn.py``;
``test_vec_normalize.py``; ``test_identity.py::test_continuous``; ``test_callbacks.py``.

The same assertions as the references, with tiny networks and few steps. DAU needs a
``dt``: Pendulum-v1 has one (0.05 s); SB3's test envs have none and DAU gets ``dt=0.05``.
TD3 makes one gradient step per ``train_freq`` after 100 steps by default; DAU gets the
same ``gradient_steps=1`` and ``learning_starts=100`` here (its own defaults follow from dt:
2.5 updates per step at dt = 0.05, after one second), so that both do the same work.
"""

from __future__ import annotations

import os
import pathlib
import warnings
from collections import OrderedDict
from copy import deepcopy
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch as th
from gymnasium import spaces
from stable_baselines3 import SAC, TD3, HerReplayBuffer
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import NStepReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.envs import (
    BitFlippingEnv,
    FakeImageEnv,
    IdentityEnvBox,
    SimpleMultiObsEnv,
)
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.utils import get_device
from stable_baselines3.common.vec_env import (
    DummyVecEnv,
    SubprocVecEnv,
    VecEnv,
    VecFrameStack,
    VecNormalize,
    VecTransposeImage,
    is_vecenv_wrapped,
)

from advantage_updating.sb3 import DAU

DAU_DT = 0.05


pytestmark = pytest.mark.usefixtures("torch_one_thread")


def _has_dt(env: Any) -> bool:
    if isinstance(env, str):
        return True
    if isinstance(env, VecEnv):
        return env.has_attr("dt")
    return hasattr(getattr(env, "unwrapped", None), "dt")


def make(cls: type[BaseAlgorithm], policy: str, env: Any, **kw: Any) -> Any:
    """``cls(policy, env, **kw)``; DAU also gets a dt where the env has none, TD3's
    defaults ``gradient_steps=1`` and ``learning_starts=100`` unless given, and no TD3-only
    arguments (``tau``)."""
    if cls is DAU:
        if not _has_dt(env):
            kw.setdefault("dt", DAU_DT)
        kw.setdefault("gradient_steps", 1)
        kw.setdefault("learning_starts", 100)
        tau = kw.pop("tau", None)
        if tau is not None:  # the counterpart: a target network with that rate per update
            kw["target_time"] = DAU_DT / tau
    return cls(policy, env, **kw)


OFF_POLICY = pytest.mark.parametrize("cls", [DAU, TD3], ids=["DAU", "TD3"])


def select_env(cls: type) -> gym.Env:
    """test_save_load.py::select_env (DQN's IdentityEnv is not needed: no DQN here)."""
    return IdentityEnvBox(-10, 10)


# -- test_save_load.py ------------------------------------------------------------------------


@OFF_POLICY
def test_save_load(tmp_path: pathlib.Path, cls: type) -> None:
    """test_save_load.py::test_save_load, whole: set_parameters' error cases and partial
    loads, save and load on every device choice, learning after load, and loading after
    th.compile (GH#2137)."""
    env = DummyVecEnv([lambda: select_env(cls)])
    model = make(cls, "MlpPolicy", env, policy_kwargs=dict(net_arch=[16]), learning_rate=1e-3)
    model.learn(total_timesteps=128)
    env.reset()
    observations = np.concatenate(
        [env.step([env.action_space.sample()])[0] for _ in range(10)], axis=0
    )
    original_params = deepcopy(model.get_parameters())

    invalid_object_params = deepcopy(original_params)
    invalid_object_params["I_should_not_be_a_valid_object"] = "and_I_am_an_invalid_tensor"
    with pytest.raises(ValueError):
        model.set_parameters(invalid_object_params, exact_match=True)
    with pytest.raises(ValueError):
        model.set_parameters(invalid_object_params, exact_match=False)

    missing_object_params = dict(list(original_params.items())[:-1])
    with pytest.raises(ValueError):
        model.set_parameters(missing_object_params, exact_match=True)

    missing_state_dict_tensor_params = {
        name: dict(list(params.items())[:-1]) for name, params in original_params.items()
    }
    with pytest.raises(RuntimeError):
        model.set_parameters(missing_state_dict_tensor_params, exact_match=True)

    random_params = {}
    for name, params in original_params.items():
        if "optim" in name:
            random_params[name] = params
        else:
            random_params[name] = OrderedDict(
                (k, th.rand_like(p)) for k, p in list(params.items())[:-1]
            )
    model.set_parameters(random_params, exact_match=False)
    new_params = model.get_parameters()
    for name in original_params:
        if "optim" in name:
            continue
        last_key = list(original_params[name].keys())[-1]
        for k in original_params[name]:
            same = th.allclose(original_params[name][k], new_params[name][k])
            assert same if k == last_key else not same, (name, k)
    params = new_params

    selected_actions, _ = model.predict(observations, deterministic=True)
    model.save(tmp_path / "test_save.zip")
    del model

    for device in ["auto", "cpu", "cuda"]:
        model = cls.load(str(tmp_path / "test_save.zip"), env=env, device=device)
        assert model.device.type == get_device(device).type
        assert model.policy.device.type == get_device(device).type
        new_params = model.get_parameters()
        for name in new_params:
            if "optim" in name:
                continue
            for key in params[name]:
                assert new_params[name][key].device.type == get_device(device).type
                assert th.allclose(params[name][key].to("cpu"), new_params[name][key].to("cpu"))
        new_selected_actions, _ = model.predict(observations, deterministic=True)
        assert np.allclose(selected_actions, new_selected_actions, 1e-4)
        model.learn(total_timesteps=128)
        del model

    model = cls.load(tmp_path / "test_save.zip")
    model.policy = th.compile(model.policy)
    model.save(tmp_path / "test_save.zip")
    cls.load(tmp_path / "test_save.zip")
    os.remove(tmp_path / "test_save.zip")


@OFF_POLICY
def test_set_env(tmp_path: pathlib.Path, cls: type) -> None:
    """test_save_load.py::test_set_env."""
    env = DummyVecEnv([lambda: select_env(cls)])
    env2 = DummyVecEnv([lambda: select_env(cls)])
    env3 = select_env(cls)
    env4 = DummyVecEnv([lambda: select_env(cls) for _ in range(2)])
    kwargs = dict(learning_starts=50, train_freq=4)
    model = make(cls, "MlpPolicy", env, policy_kwargs=dict(net_arch=[16]), **kwargs)
    model.learn(total_timesteps=64)

    model.set_env(env2, force_reset=True)
    assert model._last_obs is None
    model.learn(total_timesteps=64, reset_num_timesteps=True)
    assert model.num_timesteps == 64

    model.set_env(env3)
    model.learn(total_timesteps=64)

    with pytest.raises(AssertionError):
        model.set_env(env4)

    model.set_env(model.get_env(), force_reset=False)
    assert model._last_obs is not None
    model.learn(total_timesteps=64, reset_num_timesteps=False)
    assert model.num_timesteps == 2 * 64

    current_env = model.get_env()
    model.save(tmp_path / "test_save.zip")
    del model
    model = cls.load(tmp_path / "test_save.zip", env=current_env, force_reset=False)
    assert model._last_obs is not None
    model.learn(total_timesteps=64, reset_num_timesteps=False)
    assert model.num_timesteps == 3 * 64

    del model
    model = cls.load(tmp_path / "test_save.zip", env=env3, force_reset=True)
    assert model._last_obs is None
    model.learn(total_timesteps=64, reset_num_timesteps=False)
    assert model.num_timesteps == 3 * 64

    del model
    model = cls.load(tmp_path / "test_save.zip", env=env4)
    model.learn(total_timesteps=64)
    os.remove(tmp_path / "test_save.zip")


@OFF_POLICY
def test_exclude_include_saved_params(tmp_path: pathlib.Path, cls: type) -> None:
    """test_save_load.py::test_exclude_include_saved_params."""
    env = DummyVecEnv([lambda: select_env(cls)])
    model = make(cls, "MlpPolicy", env, policy_kwargs=dict(net_arch=[16]), verbose=2)
    model.save(tmp_path / "test_save", exclude=["verbose"])
    del model
    model = cls.load(str(tmp_path / "test_save.zip"))
    assert model.verbose != 2

    model.verbose = 2
    model.save(tmp_path / "test_save", exclude=["verbose"], include=["verbose"])
    del model
    custom_objects = dict(learning_rate=2e-5, dummy=1.0)
    model = cls.load(
        str(tmp_path / "test_save.zip"), custom_objects=custom_objects, print_system_info=True
    )
    assert model.verbose == 2
    assert model.learning_rate == custom_objects["learning_rate"]
    assert not hasattr(model, "dummy")
    os.remove(tmp_path / "test_save.zip")


def test_a_custom_learning_rate_is_per_second() -> None:
    """The loaded learning_rate of DAU, as its constructor's, is per second: the
    optimizer's rate is it times the seconds per update (checked after the load of
    test_exclude_include_saved_params, whose assertion reads the attribute only)."""
    model = make(DAU, "MlpPolicy", select_env(DAU), policy_kwargs=dict(net_arch=[4]))
    assert model.lr_schedule(1.0) == pytest.approx(model.learning_rate * model.seconds_per_update)


@OFF_POLICY
def test_save_load_replay_buffer(tmp_path: pathlib.Path, cls: type) -> None:
    """test_save_load.py::test_save_load_replay_buffer (the cpu device; cuda where
    there is one)."""
    path = pathlib.Path(tmp_path / "logs/replay_buffer.pkl")
    path.parent.mkdir(exist_ok=True, parents=True)
    model = make(
        cls,
        "MlpPolicy",
        select_env(cls),
        buffer_size=1000,
        policy_kwargs=dict(net_arch=[16]),
        learning_starts=100,
    )
    model.learn(150)
    old_replay_buffer = deepcopy(model.replay_buffer)
    model.save_replay_buffer(path)
    model.replay_buffer = None
    for device in ["cpu", "cuda"] if th.cuda.is_available() else ["cpu"]:
        model.device = th.device(device)
        model.load_replay_buffer(path)
        assert model.replay_buffer.device.type == model.device.type

    for name in ("observations", "actions", "rewards", "dones", "timeouts"):
        assert np.allclose(getattr(old_replay_buffer, name), getattr(model.replay_buffer, name))
    infos = [[{"TimeLimit.truncated": truncated}] for truncated in old_replay_buffer.timeouts]
    model.replay_buffer.extend(
        old_replay_buffer.observations,
        old_replay_buffer.observations,
        old_replay_buffer.actions,
        old_replay_buffer.rewards,
        old_replay_buffer.dones,
        infos,
    )


@OFF_POLICY
@pytest.mark.parametrize("optimize_memory_usage", [False, True])
def test_warn_buffer(recwarn: Any, cls: type, optimize_memory_usage: bool) -> None:
    """test_save_load.py::test_warn_buffer: the memory-efficient buffer warns when a new
    learn() truncates its last trajectory, and nothing else warns."""
    warnings.filterwarnings(action="ignore", category=DeprecationWarning)
    model = make(
        cls,
        "MlpPolicy",
        select_env(cls),
        buffer_size=100,
        optimize_memory_usage=optimize_memory_usage,
        replay_buffer_kwargs={"handle_timeout_termination": not optimize_memory_usage},
        policy_kwargs=dict(net_arch=[16]),
        learning_starts=10,
    )
    model.learn(50)
    model.learn(50, reset_num_timesteps=False)
    assert len(recwarn) == 0
    model.learn(50)
    if optimize_memory_usage:
        assert len(recwarn) == 1
        warning = recwarn.pop(UserWarning)
        assert "The last trajectory in the replay buffer will be truncated" in str(warning.message)
    else:
        assert len(recwarn) == 0


def _image_env(cls: type, **kw: Any) -> FakeImageEnv:
    return FakeImageEnv(screen_height=40, screen_width=40, n_channels=2, discrete=False, **kw)


@OFF_POLICY
@pytest.mark.parametrize("policy_str", ["MlpPolicy", "CnnPolicy"])
def test_save_load_policy(tmp_path: pathlib.Path, cls: type, policy_str: str) -> None:
    """test_save_load.py::test_save_load_policy (use_sde=False: SB3 skips it for TD3).
    The policy and its actor are saved and loaded alone."""
    kwargs: dict[str, Any] = dict(policy_kwargs=dict(net_arch=[16]), learning_rate=1e-3)
    if policy_str == "MlpPolicy":
        env: gym.Env = select_env(cls)
    else:
        kwargs = dict(
            buffer_size=250,
            learning_starts=100,
            policy_kwargs=dict(features_extractor_kwargs=dict(features_dim=16)),
            train_freq=2,
        )
        env = _image_env(cls)
    venv = DummyVecEnv([lambda: env])
    model = make(cls, policy_str, venv, verbose=1, **kwargs)
    model.learn(total_timesteps=128)
    venv.reset()
    observations = np.concatenate(
        [venv.step([venv.action_space.sample()])[0] for _ in range(10)], axis=0
    )

    policy = model.policy
    policy_class = policy.__class__
    actor = policy.actor
    actor_class = actor.__class__
    params = deepcopy(policy.state_dict())
    random_params = {name: th.rand_like(param) for name, param in params.items()}
    policy.load_state_dict(random_params)
    new_params = policy.state_dict()
    for k in params:
        assert not th.allclose(params[k], new_params[k]), k
    params = new_params

    selected_actions, _ = policy.predict(observations, deterministic=True)
    selected_actions_actor, _ = actor.predict(observations, deterministic=True)
    policy.save(tmp_path / "policy.pkl")
    actor.save(tmp_path / "actor.pkl")
    del policy, actor

    policy = policy_class.load(tmp_path / "policy.pkl")
    actor = actor_class.load(tmp_path / "actor.pkl")
    new_params = policy.state_dict()
    for key in params:
        assert th.allclose(params[key], new_params[key]), key
    new_selected_actions, _ = policy.predict(observations, deterministic=True)
    assert np.allclose(selected_actions, new_selected_actions, 1e-4)
    new_selected_actions_actor, _ = actor.predict(observations, deterministic=True)
    assert np.allclose(selected_actions_actor, new_selected_actions_actor, 1e-4)
    assert np.allclose(selected_actions_actor, new_selected_actions, 1e-4)
    os.remove(tmp_path / "policy.pkl")
    os.remove(tmp_path / "actor.pkl")


def test_save_load_policy_discrete(tmp_path: pathlib.Path) -> None:
    """test_save_load_policy's policy half for DAU with Discrete actions (its policy,
    argmax A~, has no actor to save alone; SB3's DQN saves its q_net instead)."""
    from stable_baselines3.common.envs import IdentityEnv

    venv = DummyVecEnv([lambda: IdentityEnv(10)])
    model = make(DAU, "MlpPolicy", venv, policy_kwargs=dict(net_arch=[16]), learning_starts=10)
    model.learn(64)
    venv.reset()
    observations = np.concatenate([venv.step([venv.action_space.sample()])[0] for _ in range(10)])
    assert model.policy.actor is None
    model.policy.load_state_dict({k: th.rand_like(p) for k, p in model.policy.state_dict().items()})
    selected, _ = model.policy.predict(observations, deterministic=True)
    model.policy.save(tmp_path / "policy.pkl")
    policy = type(model.policy).load(tmp_path / "policy.pkl")
    for key, value in model.policy.state_dict().items():
        assert th.allclose(value, policy.state_dict()[key])
    np.testing.assert_array_equal(policy.predict(observations, deterministic=True)[0], selected)


@OFF_POLICY
def test_save_load_env_cnn(tmp_path: pathlib.Path, cls: type) -> None:
    """test_save_load.py::test_save_load_env_cnn (the off-policy half)."""
    env = _image_env(cls)
    kwargs: dict[str, Any] = dict(policy_kwargs=dict(net_arch=[32]))
    kwargs.update(dict(buffer_size=100, learning_starts=50, train_freq=4))
    model = make(cls, "CnnPolicy", env, **kwargs).learn(100)
    model.save(tmp_path / "test_save")
    if cls is DAU:  # load takes no dt of its own (refused only if it differs)
        kwargs.setdefault("gradient_steps", 1)
    cls.load(str(tmp_path / "test_save.zip"), env=env, **kwargs).learn(100)
    os.remove(tmp_path / "test_save.zip")


# -- test_dict_env.py -------------------------------------------------------------------------


class DummyDictEnv(gym.Env):
    """test_dict_env.py's DummyDictEnv."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human"]}

    def __init__(
        self,
        use_discrete_actions: bool = False,
        channel_last: bool = False,
        nested_dict_obs: bool = False,
        vec_only: bool = False,
    ) -> None:
        super().__init__()
        if use_discrete_actions:
            self.action_space = spaces.Discrete(3)
        else:
            self.action_space = spaces.Box(low=-1, high=1, shape=(2,), dtype=np.float32)
        obs_shape = (36, 36, 1) if channel_last else (1, 36, 36)
        self.observation_space = spaces.Dict(
            {
                "img": spaces.Box(low=0, high=255, shape=obs_shape, dtype=np.uint8),
                "vec": spaces.Box(low=-1, high=1, shape=(2,), dtype=np.float32),
                "discrete": spaces.Discrete(4),
            }
        )
        if vec_only:
            self.observation_space = spaces.Dict(
                {"vec": spaces.Box(low=-1, high=1, shape=(2,), dtype=np.float32)}
            )
        if nested_dict_obs:
            self.observation_space.spaces["nested-dict"] = spaces.Dict(
                {"nested-dict-discrete": spaces.Discrete(4)}
            )

    def seed(self, seed: int | None = None) -> None:
        if seed is not None:
            self.observation_space.seed(seed)

    def step(self, action: Any) -> Any:
        return self.observation_space.sample(), 0.0, False, False, {}

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> Any:
        if seed is not None:
            self.observation_space.seed(seed)
        return self.observation_space.sample(), {}

    def render(self) -> None:
        pass


OFF_POLICY_KW = dict(buffer_size=100, train_freq=8, gradient_steps=1)


@OFF_POLICY
def test_consistency(cls: type) -> None:
    """test_dict_env.py::test_consistency: a Dict of one vector and the flattened vector
    give the same networks, so the same actions before and after learning."""
    dict_env = DummyDictEnv(vec_only=True)
    dict_env.seed(10)
    dict_env = gym.wrappers.TimeLimit(dict_env, 100)
    env = gym.wrappers.FlattenObservation(dict_env)
    obs, _ = dict_env.reset()
    kwargs: dict[str, Any] = dict(OFF_POLICY_KW, policy_kwargs=dict(net_arch=[8, 8]))
    dict_model = make(cls, "MultiInputPolicy", dict_env, gamma=0.5, seed=1, **deepcopy(kwargs))
    action_before_learning_1, _ = dict_model.predict(obs, deterministic=True)
    dict_model.learn(total_timesteps=128)
    normal_model = make(cls, "MlpPolicy", env, gamma=0.5, seed=1, **deepcopy(kwargs))
    action_before_learning_2, _ = normal_model.predict(obs["vec"], deterministic=True)
    normal_model.learn(total_timesteps=128)
    action_1, _ = dict_model.predict(obs, deterministic=True)
    action_2, _ = normal_model.predict(obs["vec"], deterministic=True)
    assert np.allclose(action_before_learning_1, action_before_learning_2)
    assert np.allclose(action_1, action_2)


DICT_KW = dict(
    buffer_size=250,
    policy_kwargs=dict(net_arch=[16], features_extractor_kwargs=dict(cnn_output_dim=16)),
    train_freq=8,
    gradient_steps=1,
)


@OFF_POLICY
@pytest.mark.parametrize("channel_last", [False, True])
def test_dict_spaces(cls: type, channel_last: bool) -> None:
    """test_dict_env.py::test_dict_spaces: image, vector and Discrete observations."""
    env = gym.wrappers.TimeLimit(DummyDictEnv(channel_last=channel_last), 100)
    model = make(cls, "MultiInputPolicy", env, gamma=0.5, seed=1, **deepcopy(DICT_KW))
    model.learn(total_timesteps=128)
    evaluate_policy(model, env, n_eval_episodes=5, warn=False)


def test_dict_spaces_discrete_actions() -> None:
    """test_dict_env.py::test_dict_spaces as SB3 runs it for DQN (Discrete actions), for
    DAU, which takes both."""
    env = gym.wrappers.TimeLimit(DummyDictEnv(use_discrete_actions=True), 100)
    model = make(DAU, "MultiInputPolicy", env, seed=1, learning_starts=0, **deepcopy(DICT_KW))
    model.learn(total_timesteps=128)
    evaluate_policy(model, env, n_eval_episodes=5, warn=False)


@OFF_POLICY
@pytest.mark.parametrize("channel_last", [False, True])
def test_dict_vec_framestack(cls: type, channel_last: bool) -> None:
    """test_dict_env.py::test_dict_vec_framestack."""
    channels_order = {"vec": None, "img": "last" if channel_last else "first"}
    env = DummyVecEnv(
        [
            lambda: SimpleMultiObsEnv(
                random_start=True, discrete_actions=False, channel_last=channel_last
            )
        ]
    )
    env = VecFrameStack(env, n_stack=3, channels_order=channels_order)
    kwargs = dict(
        buffer_size=64,
        policy_kwargs=dict(net_arch=[8], features_extractor_kwargs=dict(cnn_output_dim=8)),
        train_freq=8,
        gradient_steps=1,
    )
    model = make(cls, "MultiInputPolicy", env, gamma=0.5, seed=1, **kwargs)
    model.learn(total_timesteps=128)
    evaluate_policy(model, env, n_eval_episodes=5, warn=False)


@OFF_POLICY
def test_dict_vec_normalize(cls: type) -> None:
    """test_dict_env.py::test_vec_normalize: VecNormalize of one key of a Dict."""
    env = DummyVecEnv([lambda: gym.wrappers.TimeLimit(DummyDictEnv(), 100)])
    env = VecNormalize(env, norm_obs_keys=["vec"])
    model = make(cls, "MultiInputPolicy", env, gamma=0.5, seed=1, **deepcopy(DICT_KW))
    model.learn(total_timesteps=128)
    evaluate_policy(model, env, n_eval_episodes=5, warn=False)


@OFF_POLICY
def test_dict_nested(cls: type) -> None:
    """test_dict_env.py::test_dict_nested (run there for PPO): nested Dict observation
    spaces are refused with NotImplementedError, by SB3's env check."""
    with pytest.raises(NotImplementedError):
        make(cls, "MultiInputPolicy", DummyDictEnv(nested_dict_obs=True), seed=1)


@pytest.mark.parametrize("policy", ["MlpPolicy", "CnnPolicy"])
def test_policy_hint(policy: str) -> None:
    """test_dict_env.py::test_policy_hint (run there for PPO): the wrong policy for a Dict
    observation space is refused with ValueError."""
    with pytest.raises(ValueError, match="MultiInputPolicy"):
        make(DAU, policy, BitFlippingEnv(n_bits=4, continuous=True))


def test_n_steps_with_dict_observations_is_refused() -> None:
    """SB3's off-policy set-up asserts that n-step returns have Box observations; DAU
    says so with a ValueError."""
    with pytest.raises(ValueError, match=r"n_steps=3.*Dict"):
        make(DAU, "MultiInputPolicy", DummyDictEnv(vec_only=True), n_steps=3)
    with pytest.raises(AssertionError, match="N-step"):
        TD3("MultiInputPolicy", DummyDictEnv(vec_only=True), n_steps=3)


# -- test_her.py ------------------------------------------------------------------------------


def _bits(**kw: Any) -> Any:
    return lambda: BitFlippingEnv(n_bits=4, continuous=True, **kw)


@OFF_POLICY
@pytest.mark.parametrize("image_obs_space", [True, False])
def test_her(cls: type, image_obs_space: bool) -> None:
    """test_her.py::test_her: HerReplayBuffer's goal relabelling feeds DAU's update as
    any replay buffer (the relabelled rewards are the env's compute_reward, per step)."""
    env_fn = _bits(image_obs_space=image_obs_space)
    env = make_vec_env(env_fn, 1)
    model = make(
        cls,
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=dict(
            n_sampled_goal=2, goal_selection_strategy="future", copy_info_dict=True
        ),
        train_freq=4,
        gradient_steps=1,
        policy_kwargs=dict(net_arch=[16]),
        learning_starts=100,
        buffer_size=int(2e4),
    )
    model.learn(total_timesteps=150)
    evaluate_policy(model, Monitor(env_fn()))


def test_her_discrete_actions() -> None:
    """test_her.py::test_her as SB3 runs it for DQN (Discrete actions), for DAU."""
    env = make_vec_env(lambda: BitFlippingEnv(n_bits=4, continuous=False), 1)
    model = make(
        DAU,
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=dict(n_sampled_goal=2, goal_selection_strategy="future"),
        train_freq=4,
        policy_kwargs=dict(net_arch=[16]),
        learning_starts=100,
        buffer_size=int(2e4),
    )
    model.learn(total_timesteps=150)
    evaluate_policy(model, Monitor(BitFlippingEnv(n_bits=4, continuous=False)))


@OFF_POLICY
def test_her_multiprocessing(cls: type) -> None:
    """test_her.py::test_multiprocessing (vector observations): HER over SubprocVecEnv."""
    env = make_vec_env(_bits(), n_envs=2, vec_env_cls=SubprocVecEnv)
    try:
        model = make(
            cls,
            "MultiInputPolicy",
            env,
            replay_buffer_class=HerReplayBuffer,
            buffer_size=int(2e4),
            train_freq=4,
            policy_kwargs=dict(net_arch=[8]),
        )
        model.learn(total_timesteps=150)
    finally:
        env.close()


@pytest.mark.parametrize("cls", [DAU, SAC], ids=["DAU", "SAC"])
@pytest.mark.parametrize("goal_selection_strategy", ["final", "episode", "future"])
def test_goal_selection_strategy(cls: type, goal_selection_strategy: str) -> None:
    """test_her.py::test_goal_selection_strategy (SAC there), with an action noise."""
    env = make_vec_env(_bits(), 2)
    model = make(
        cls,
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=dict(
            goal_selection_strategy=goal_selection_strategy, n_sampled_goal=2
        ),
        train_freq=4,
        gradient_steps=2,
        policy_kwargs=dict(net_arch=[16]),
        learning_starts=100,
        buffer_size=int(1e5),
        action_noise=NormalActionNoise(np.zeros(1), 0.1 * np.ones(1)),
    )
    assert model.action_noise is not None
    model.learn(total_timesteps=150)


@OFF_POLICY
def test_her_save_load(tmp_path: pathlib.Path, cls: type) -> None:
    """test_her.py::test_save_load: with HER, parameters and predictions survive save and
    load, custom_objects and load's keyword arguments replace the saved ones. (TD3's
    tau=0.05 is DAU's target_time = dt / 0.05.)"""
    n_envs = 2
    env = make_vec_env(_bits(), n_envs)
    model = make(
        cls,
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=dict(n_sampled_goal=2, goal_selection_strategy="future"),
        verbose=0,
        tau=0.05,
        batch_size=128,
        learning_rate=0.001,
        policy_kwargs=dict(net_arch=[16]),
        buffer_size=int(1e5),
        gamma=0.98,
        gradient_steps=n_envs,
        train_freq=4,
        learning_starts=100,
    )
    model.learn(total_timesteps=150)
    env.reset()
    action = np.array([env.action_space.sample() for _ in range(n_envs)])
    observations = env.step(action)[0]
    params = deepcopy(model.policy.state_dict())
    model.policy.load_state_dict({k: th.rand_like(p) for k, p in params.items()})
    new_params = model.policy.state_dict()
    for k in params:
        assert not th.allclose(params[k], new_params[k]), k
    params = new_params
    selected_actions, _ = model.predict(observations, deterministic=True)
    model.save(tmp_path / "test_save.zip")
    del model

    custom_objects = dict(learning_rate=2e-5, dummy=1.0)
    model_ = cls.load(
        str(tmp_path / "test_save.zip"), env=env, custom_objects=custom_objects, verbose=2
    )
    assert model_.verbose == 2
    assert model_.learning_rate == custom_objects["learning_rate"]
    assert not hasattr(model_, "dummy")

    model = cls.load(str(tmp_path / "test_save.zip"), env=env)
    new_params = model.policy.state_dict()
    for key in params:
        assert th.allclose(params[key], new_params[key]), key
    new_selected_actions, _ = model.predict(observations, deterministic=True)
    assert np.allclose(selected_actions, new_selected_actions, 1e-4)
    model.learn(total_timesteps=150)

    model = cls.load(str(tmp_path / "test_save.zip"), env=env, verbose=3, learning_rate=2.0)
    assert model.learning_rate == 2.0
    assert model.verbose == 3
    os.remove(tmp_path / "test_save.zip")


@pytest.mark.parametrize("cls", [DAU, SAC], ids=["DAU", "SAC"])
@pytest.mark.parametrize("truncate_last_trajectory", [False, True])
def test_her_save_load_replay_buffer(
    tmp_path: pathlib.Path, recwarn: Any, cls: type, truncate_last_trajectory: bool
) -> None:
    """test_her.py::test_save_load_replay_buffer (SAC there; one env)."""
    warnings.filterwarnings(action="ignore", category=DeprecationWarning)
    path = pathlib.Path(tmp_path / "replay_buffer.pkl")
    env = make_vec_env(_bits(), 1)
    model = make(
        cls,
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=dict(n_sampled_goal=2, goal_selection_strategy="future"),
        gradient_steps=1,
        train_freq=4,
        buffer_size=int(2e4),
        policy_kwargs=dict(net_arch=[16]),
        seed=0,
    )
    model.learn(200)
    old_replay_buffer = deepcopy(model.replay_buffer)
    model.save_replay_buffer(path)
    del model.replay_buffer
    with pytest.raises(AttributeError):
        model.replay_buffer  # noqa: B018
    assert len(recwarn) == 0

    model.load_replay_buffer(path, truncate_last_traj=truncate_last_trajectory)
    unfinished = (old_replay_buffer.dones[old_replay_buffer.pos - 1] == 0).any()
    if truncate_last_trajectory and unfinished:
        assert len(recwarn) == 1
        warning = recwarn.pop(UserWarning)
        assert "The last trajectory in the replay buffer will be truncated" in str(warning.message)
    else:
        assert len(recwarn) == 0

    replay_buffer = model.replay_buffer
    pos = replay_buffer.pos
    for key in ["observation", "desired_goal", "achieved_goal"]:
        assert np.allclose(
            old_replay_buffer.observations[key][:pos], replay_buffer.observations[key][:pos]
        )
        assert np.allclose(
            old_replay_buffer.next_observations[key][:pos],
            replay_buffer.next_observations[key][:pos],
        )
    assert np.allclose(old_replay_buffer.actions[:pos], replay_buffer.actions[:pos])
    assert np.allclose(old_replay_buffer.rewards[:pos], replay_buffer.rewards[:pos])
    assert np.allclose(old_replay_buffer.dones[: pos - 1], replay_buffer.dones[: pos - 1])
    model.learn(200, reset_num_timesteps=truncate_last_trajectory)


@pytest.mark.parametrize("cls", [DAU, SAC], ids=["DAU", "SAC"])
def test_her_full_replay_buffer(cls: type) -> None:
    """test_her.py::test_full_replay_buffer (SAC there): a full buffer does not sample
    the unfinished episode."""
    env = make_vec_env(_bits(), 2)
    model = make(
        cls,
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=dict(n_sampled_goal=2, goal_selection_strategy="future"),
        gradient_steps=1,
        train_freq=4,
        policy_kwargs=dict(net_arch=[16]),
        learning_starts=8,
        buffer_size=40,
        verbose=1,
        seed=757,
    )
    model.learn(total_timesteps=100)


# -- test_n_step_replay.py --------------------------------------------------------------------


@OFF_POLICY
def test_n_step_run(cls: type) -> None:
    """test_n_step_replay.py::test_run: n_steps > 1 sets up an NStepReplayBuffer. For
    DAU its gamma is the discount per step, gamma**dt (gamma is per second)."""
    env = make_vec_env("Pendulum-v1", n_envs=2)
    gamma = 0.989
    model = make(
        cls,
        "MlpPolicy",
        env,
        train_freq=4,
        n_steps=3,
        policy_kwargs=dict(net_arch=[16]),
        learning_starts=100,
        buffer_size=int(2e4),
        gamma=gamma,
    )
    assert isinstance(model.replay_buffer, NStepReplayBuffer)
    assert model.replay_buffer.n_steps == 3
    step_gamma = gamma**0.05 if cls is DAU else gamma
    assert model.replay_buffer.gamma == pytest.approx(step_gamma, rel=1e-12)
    model.learn(total_timesteps=150)


def test_n_step_targets_use_the_buffers_discounts() -> None:
    """DAU's target with n-step returns: R_n + (1 - done) g**k V(s_k), k the steps taken,
    against the same computed by hand from the buffer's sample (g = gamma**dt)."""
    model = make(
        DAU,
        "MlpPolicy",
        "Pendulum-v1",
        n_steps=3,
        gamma=0.5,
        learning_starts=10,
        policy_kwargs=dict(net_arch=[8]),
        seed=0,
    )
    model.learn(40)
    g = 0.5**0.05
    th.manual_seed(0)
    data = model.replay_buffer.sample(64)
    powers = np.array([g, g**2, g**3], dtype=np.float32)
    discounts = data.discounts.numpy().ravel()
    assert np.isclose(discounts[:, None], powers[None, :], rtol=1e-6).any(axis=1).all()
    # The loss the update minimizes, recomputed from the sample as the docs state it.
    with th.no_grad():
        v = model.critic.value(data.observations)
        next_v = model.critic.value(data.next_observations)
        pi = model.actor(data.observations)
        adv = model.critic.advantage(data.observations, data.actions) - model.critic.advantage(
            data.observations, pi
        )
        delta = (data.rewards + (1 - data.dones) * data.discounts * next_v - v) / 0.05 - adv
    seen: dict[str, float] = {}

    def record(key: str, value: Any, **_: Any) -> None:
        seen[key] = value

    # One update on that sample, the optimizers' steps left out: the logged loss is the
    # one before the step.
    model.critic.optimizer.step = lambda *a, **k: None  # type: ignore[method-assign]
    model.actor.optimizer.step = lambda *a, **k: None  # type: ignore[method-assign]
    model.replay_buffer.sample = lambda *a, **k: data  # type: ignore[method-assign]
    model.logger.record = record  # type: ignore[method-assign]
    model.train(1, 64)
    assert seen["train/critic_loss"] == pytest.approx(float((delta**2).mean()), rel=1e-5)


def test_an_n_step_buffer_with_another_discount_is_refused() -> None:
    """An NStepReplayBuffer given with a gamma other than DAU's step discount would
    discount the n-step rewards and the bootstrap over different horizons: refused."""
    kw: dict[str, Any] = dict(replay_buffer_class=NStepReplayBuffer, gamma=0.9)
    with pytest.raises(ValueError, match=r"gamma=0\.9 is not DAU's discount per step"):
        make(DAU, "MlpPolicy", "Pendulum-v1", replay_buffer_kwargs=dict(gamma=0.9), **kw)
    model = make(DAU, "MlpPolicy", "Pendulum-v1", replay_buffer_kwargs=dict(n_steps=2), **kw)
    assert model.replay_buffer.gamma == pytest.approx(0.9**0.05, rel=1e-12)
    with pytest.raises(ValueError, match="n_steps"):
        make(DAU, "MlpPolicy", "Pendulum-v1", n_steps=0)


# -- test_custom_policy.py --------------------------------------------------------------------


@OFF_POLICY
@pytest.mark.parametrize("net_arch", [[], [4], [4, 4], dict(qf=[8], pi=[8, 4])], ids=str)
def test_custom_offpolicy(cls: type, net_arch: Any) -> None:
    """test_custom_policy.py::test_custom_offpolicy."""
    make(
        cls,
        "MlpPolicy",
        "Pendulum-v1",
        policy_kwargs=dict(net_arch=net_arch),
        learning_starts=100,
        train_freq=2,
    ).learn(128)


@OFF_POLICY
@pytest.mark.parametrize("optimizer_kwargs", [None, dict(weight_decay=0.0)])
def test_custom_optimizer(cls: type, optimizer_kwargs: Any) -> None:
    """test_custom_policy.py::test_custom_optimizer."""
    policy_kwargs = dict(
        optimizer_class=th.optim.AdamW, optimizer_kwargs=optimizer_kwargs, net_arch=[16]
    )
    model = make(
        cls,
        "MlpPolicy",
        "Pendulum-v1",
        policy_kwargs=policy_kwargs,
        learning_starts=100,
        train_freq=2,
    )
    model.learn(256)
    assert isinstance(model.critic.optimizer, th.optim.AdamW)


# -- test_predict.py, test_spaces.py ----------------------------------------------------------


@OFF_POLICY
def test_auto_wrap(cls: type) -> None:
    """test_predict.py::test_auto_wrap."""
    make(cls, "MlpPolicy", gym.make("Pendulum-v1"), policy_kwargs=dict(net_arch=[8])).learn(100)


def test_predict_discrete() -> None:
    """test_predict.py::test_predict on CartPole-v1 (run there for DQN, skipped for
    TD3, which has no Discrete actions), for DAU with a dt (CartPole-v1's tau, 0.02 s)."""
    model = DAU("MlpPolicy", "CartPole-v1", dt=0.02, policy_kwargs=dict(net_arch=[8]))
    env = gym.make("CartPole-v1")
    vec_env = DummyVecEnv([lambda: gym.make("CartPole-v1"), lambda: gym.make("CartPole-v1")])
    obs, _ = env.reset()
    action, _ = model.predict(obs)
    assert isinstance(action, np.ndarray)
    assert action.shape == env.action_space.shape
    assert env.action_space.contains(action)
    vec_env_obs = vec_env.reset()
    action, _ = model.predict(vec_env_obs)
    assert isinstance(action, np.ndarray) and action.shape[0] == vec_env_obs.shape[0]


class SubClassedBox(spaces.Box):
    pass


class CustomSubClassedSpaceEnv(gym.Env):
    """test_predict.py's CustomSubClassedSpaceEnv."""

    def __init__(self) -> None:
        super().__init__()
        self.observation_space = SubClassedBox(-1, 1, shape=(2,), dtype=np.float32)
        self.action_space = SubClassedBox(-1, 1, shape=(2,), dtype=np.float32)

    def reset(self, seed: int | None = None, options: dict | None = None) -> Any:
        return self.observation_space.sample(), {}

    def step(self, action: Any) -> Any:
        return self.observation_space.sample(), 0.0, np.random.rand() > 0.5, False, {}  # noqa: NPY002


@OFF_POLICY
def test_subclassed_space_env(cls: type) -> None:
    """test_predict.py::test_subclassed_space_env."""
    env = CustomSubClassedSpaceEnv()
    model = make(cls, "MlpPolicy", env, policy_kwargs=dict(net_arch=[32]))
    model.learn(300)
    obs, _ = env.reset()
    env.step(model.predict(obs))


BOX32 = spaces.Box(low=-1, high=1, shape=(2,), dtype=np.float32)
BOX64 = spaces.Box(low=-1, high=1, shape=(2,), dtype=np.float64)


class DummyEnv(gym.Env):
    """test_spaces.py's DummyEnv."""

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space) -> None:
        self.observation_space, self.action_space = observation_space, action_space

    def step(self, action: Any) -> Any:
        return self.observation_space.sample(), 0.0, False, False, {}

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> Any:
        if seed is not None:
            super().reset(seed=seed)
        return self.observation_space.sample(), {}


@OFF_POLICY
@pytest.mark.parametrize(
    "obs_space",
    [spaces.MultiDiscrete([4, 3]), spaces.MultiBinary(8), spaces.MultiBinary((3, 2))],
    ids=["MultiDiscrete", "MultiBinary8", "MultiBinary3x2"],
)
def test_identity_spaces(cls: type, obs_space: spaces.Space) -> None:
    """test_spaces.py::test_identity_spaces (200 steps, not 500)."""
    env = gym.wrappers.TimeLimit(DummyEnv(obs_space, BOX32), max_episode_steps=100)
    model = make(cls, "MlpPolicy", env, gamma=0.5, seed=1, policy_kwargs=dict(net_arch=[16]))
    model.learn(total_timesteps=200)
    evaluate_policy(model, env, n_eval_episodes=5, warn=False)


@pytest.mark.parametrize("env", ["Pendulum-v1", "CartPole-v1"])
@OFF_POLICY
def test_action_spaces(cls: type, env: str) -> None:
    """test_spaces.py::test_action_spaces: TD3 refuses CartPole-v1's Discrete actions
    (AssertionError); DAU takes them (argmax A~, as DQN; dt: CartPole's tau)."""
    kwargs = dict(learning_starts=2, train_freq=32)
    supported = env == "Pendulum-v1" or cls is DAU
    if cls is DAU and env == "CartPole-v1":
        kwargs["dt"] = 0.02
    if supported:
        make(cls, "MlpPolicy", env, **kwargs)
    else:
        with pytest.raises(AssertionError):
            cls("MlpPolicy", env)


@OFF_POLICY
def test_unsupported_action_spaces(cls: type) -> None:
    """SB3's check of the action space (AssertionError) refuses MultiDiscrete and
    MultiBinary actions for both."""
    for action_space in (spaces.MultiDiscrete([3, 2]), spaces.MultiBinary(3)):
        with pytest.raises(AssertionError, match="action space"):
            make(cls, "MlpPolicy", DummyEnv(BOX32, action_space))


@OFF_POLICY
@pytest.mark.parametrize(
    "obs_space",
    [spaces.Dict({"a": BOX32, "b": BOX32}), spaces.Dict({"a": BOX32, "b": BOX64})],
    ids=["dict32", "dict32_64"],
)
@pytest.mark.parametrize("action_space", [BOX32, BOX64], ids=["float32", "float64"])
def test_float64_action_space_dict(
    cls: type, obs_space: spaces.Space, action_space: spaces.Space
) -> None:
    """test_spaces.py::test_float64_action_space with Dict observations
    (MultiInputPolicy; the Box ones are in test_peer_conventions_lq.py)."""
    env = gym.wrappers.TimeLimit(DummyEnv(obs_space, action_space), max_episode_steps=200)
    model = make(
        cls, "MultiInputPolicy", env, learning_starts=60, policy_kwargs=dict(net_arch=[12])
    )
    model.learn(64)
    initial_obs, _ = env.reset()
    action, _ = model.predict(initial_obs, deterministic=False)
    assert action.dtype == env.action_space.dtype


# -- test_cnn.py ------------------------------------------------------------------------------


@OFF_POLICY
def test_cnn(tmp_path: pathlib.Path, cls: type) -> None:
    """test_cnn.py::test_cnn (share_features_extractor=False, the off-policy case; 100
    steps, not 250): a channel-last image env is wrapped in VecTransposeImage, and the
    loaded model predicts as the saved one."""
    env = FakeImageEnv(screen_height=40, screen_width=40, n_channels=1, discrete=False)
    kwargs = dict(
        buffer_size=250,
        policy_kwargs=dict(features_extractor_kwargs=dict(features_dim=32)),
        seed=1,
        train_freq=8,
    )
    model = make(cls, "CnnPolicy", env, **kwargs).learn(100)
    assert is_vecenv_wrapped(model.get_env(), VecTransposeImage)
    obs, _ = env.reset()
    for _ in range(10):
        model.predict(obs, deterministic=False)
    action, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "cnn_model.zip")
    del model
    model = cls.load(tmp_path / "cnn_model.zip")
    assert np.allclose(action, model.predict(obs, deterministic=True)[0])


def test_share_features_extractor_is_refused() -> None:
    """test_cnn.py::test_features_extractor_target_net's share_features_extractor=True:
    TD3's actor and critic can share one features extractor; DAU's V, A~ and actor each
    have their own (V's gradient in the critic's loss is 1/dt times A~'s, the actor's is
    A~ alone), and True is refused naming the reason (False, DAU's way, is taken)."""
    with pytest.raises(ValueError, match=r"share_features_extractor must be False.*1/dt"):
        make(
            DAU,
            "MlpPolicy",
            "Pendulum-v1",
            policy_kwargs=dict(share_features_extractor=True, net_arch=[4]),
        )


@OFF_POLICY
def test_features_extractor_target_net(cls: type) -> None:
    """test_cnn.py::test_features_extractor_target_net (not shared): the target starts
    equal to the critic (DAU: V), training separates them; with tau = 0 a train step
    leaves the target and moves the critic; with the learning rate 0 and tau > 0 the
    target moves and the critic does not. DAU's tau is set from target_time, as the
    reference sets TD3's attribute."""

    def params_should_match(a: Any, b: Any) -> None:
        for p, q in zip(a, b, strict=True):
            assert th.allclose(p, q)

    def params_should_differ(a: Any, b: Any) -> None:
        assert not all(th.allclose(p, q) for p, q in zip(a, b, strict=True))

    env = FakeImageEnv(screen_height=36, screen_width=36, n_channels=1, discrete=False)
    kwargs: dict[str, Any] = dict(
        buffer_size=100,
        learning_starts=50,
        policy_kwargs=dict(features_extractor_kwargs=dict(features_dim=8)),
        learning_rate=1e-3,
    )
    kwargs["policy_kwargs"]["share_features_extractor"] = False
    if cls is TD3:
        kwargs["policy_delay"] = 1
    else:
        kwargs["target_time"] = 1.0
        # Per second: one update per step of dt seconds makes it 1e-3 per update.
        kwargs["learning_rate"] = 1e-3 / DAU_DT

    def nets(model: Any) -> tuple[Any, Any]:
        if cls is DAU:
            return model.critic.value, model.value_target
        return model.critic, model.critic_target

    model = make(cls, "CnnPolicy", env, seed=0, **deepcopy(kwargs))
    assert id(model.policy.actor.features_extractor) != id(nets(model)[0].features_extractor)
    critic, target = nets(model)
    params_should_match(critic.parameters(), target.parameters())
    model.learn(100)
    critic, target = nets(model)
    params_should_differ(critic.parameters(), target.parameters())

    model = make(cls, "CnnPolicy", env, seed=0, **deepcopy(kwargs)).learn(10)
    critic, target = nets(model)
    original_param = deepcopy(list(critic.parameters()))
    original_target_param = deepcopy(list(target.parameters()))
    model.tau = 0.0
    model.train(gradient_steps=1)
    params_should_match(original_target_param, target.parameters())
    params_should_differ(original_param, critic.parameters())

    original_param = deepcopy(list(critic.parameters()))
    model.lr_schedule = lambda _: 0.0
    if cls is DAU:
        model.actor_lr_schedule = lambda _: 0.0
    model.tau = 0.01
    model.train(gradient_steps=1)
    params_should_differ(original_target_param, target.parameters())
    params_should_match(original_param, critic.parameters())


@OFF_POLICY
@pytest.mark.parametrize("normalize_images", [True, False])
def test_image_like_input(cls: type, normalize_images: bool) -> None:
    """test_cnn.py::test_image_like_input: image-like observations with
    normalize_images=False under VecNormalize."""
    env = FakeImageEnv(
        screen_height=36, screen_width=36, n_channels=1, channel_first=True, discrete=False
    )
    vec_env = VecNormalize(DummyVecEnv([lambda: env]))
    kwargs = dict(
        policy_kwargs=dict(
            normalize_images=normalize_images, features_extractor_kwargs=dict(features_dim=32)
        ),
        seed=1,
        buffer_size=250,
    )
    if normalize_images:
        with pytest.raises(AssertionError):
            make(cls, "CnnPolicy", vec_env, **kwargs).learn(128)
    else:
        make(cls, "CnnPolicy", vec_env, **kwargs).learn(128)


# -- test_vec_normalize.py, test_identity.py, test_callbacks.py -------------------------------


@OFF_POLICY
def test_offpolicy_normalization(cls: type) -> None:
    """test_vec_normalize.py::test_offpolicy_normalization."""

    def make_env() -> gym.Env:
        return Monitor(gym.make("Pendulum-v1"))

    env = VecNormalize(
        DummyVecEnv([make_env]), norm_obs=True, norm_reward=True, clip_obs=10.0, clip_reward=10.0
    )
    eval_env = VecNormalize(
        DummyVecEnv([make_env]),
        training=False,
        norm_obs=True,
        norm_reward=False,
        clip_obs=10.0,
        clip_reward=10.0,
    )
    model = make(
        cls, "MlpPolicy", env, verbose=1, learning_starts=100, policy_kwargs=dict(net_arch=[16])
    )
    assert model.get_vec_normalize_env() is env
    model.set_env(eval_env)
    assert model.get_vec_normalize_env() is eval_env
    model.learn(total_timesteps=10)
    model.set_env(env)
    model.learn(total_timesteps=150)
    assert isinstance(model.get_vec_normalize_env(), VecNormalize)


@OFF_POLICY
def test_continuous(cls: type) -> None:
    """test_identity.py::test_continuous: learn the identity (reward 1 within 0.5 of the
    observation) in 400 steps, 90 of 100 per episode. DAU at dt = 1 s: its rates per
    second are then TD3's per step (learning_rate, gamma, one update per step), and the
    actor gets TD3's one learning rate too (DAU's default actor rate is 1/5 of the
    critic's: with it DAU reaches 69 here in 400 steps, not 90)."""
    env = IdentityEnvBox(eps=0.5)
    kwargs: dict[str, Any] = dict(policy_kwargs=dict(net_arch=[64, 64]), seed=0, gamma=0.95)
    kwargs["action_noise"] = NormalActionNoise(mean=np.zeros(1), sigma=0.1 * np.ones(1))
    if cls is DAU:
        kwargs.update(dt=1.0, learning_starts=100, actor_learning_rate=1e-3)
    model = make(cls, "MlpPolicy", env, learning_rate=1e-3, **kwargs).learn(400)
    evaluate_policy(model, env, n_eval_episodes=20, reward_threshold=90, warn=False)


class AlwaysFailCallback(BaseCallback):
    """test_callbacks.py's AlwaysFailCallback."""

    def __init__(self, callback_false_value: Any, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.callback_false_value = callback_false_value

    def _on_step(self) -> bool:
        return self.callback_false_value


@pytest.mark.parametrize("cls", [DAU, SAC], ids=["DAU", "SAC"])
@pytest.mark.parametrize(
    "callback_false_value", [False, np.bool_(0), th.tensor(0, dtype=th.bool)], ids=str
)
def test_callbacks_can_cancel_runs(cls: type, callback_false_value: Any) -> None:
    """test_callbacks.py::test_callbacks_can_cancel_runs (SAC there)."""
    assert not callback_false_value
    model = make(
        cls,
        "MlpPolicy",
        "Pendulum-v1",
        learning_starts=1,
        buffer_size=1,
        batch_size=1,
        policy_kwargs=dict(net_arch=[2]),
    )
    callback = AlwaysFailCallback(callback_false_value=callback_false_value)
    model.learn(10, callback=callback)
    assert callback.n_calls == 1


def test_an_env_without_dt_under_subproc_vec_env_stays_alive() -> None:
    """DAU looks for the env's dt with has_attr: a get_attr of a missing attribute kills a
    SubprocVecEnv's worker (the AttributeError ends its loop), and the env with it."""
    env = make_vec_env(
        lambda: IdentityEnvBox(-1, 1),
        n_envs=2,
        vec_env_cls=SubprocVecEnv,
        vec_env_kwargs=dict(start_method="fork"),  # the workers need no torch: fork is quick
    )
    try:
        with pytest.raises(ValueError, match="dt is required"):
            DAU("MlpPolicy", env)
        model = DAU("MlpPolicy", env, dt=DAU_DT, policy_kwargs=dict(net_arch=[4]))
        model.learn(8)
        assert env.has_attr("eps") and not env.has_attr("dt")
    finally:
        env.close()


# -- test_run.py (the cases test_peer_conventions_lq.py does not run) ---------------------------


@OFF_POLICY
@pytest.mark.parametrize("noise", ["normal", "ornstein-uhlenbeck"])
def test_deterministic_pg(cls: type, noise: str) -> None:
    """test_run.py::test_deterministic_pg: SB3's action noises in place of DAU's own."""
    from stable_baselines3.common.noise import OrnsteinUhlenbeckActionNoise

    kind = NormalActionNoise if noise == "normal" else OrnsteinUhlenbeckActionNoise
    model = make(
        cls,
        "MlpPolicy",
        "Pendulum-v1",
        policy_kwargs=dict(net_arch=[16, 16]),
        learning_starts=100,
        verbose=1,
        buffer_size=250,
        action_noise=kind(np.zeros(1), 0.1 * np.ones(1)),
    )
    model.learn(total_timesteps=200)


@OFF_POLICY
def test_offpolicy_multi_env(cls: type) -> None:
    """test_run.py::test_offpolicy_multi_env, its first half: two envs with time limits,
    an action noise given for one env made a VectorizedActionNoise."""
    from stable_baselines3.common.noise import VectorizedActionNoise

    env = make_vec_env(lambda: gym.wrappers.TimeLimit(gym.make("Pendulum-v1"), 50), n_envs=2)
    model = make(
        cls,
        "MlpPolicy",
        env,
        policy_kwargs=dict(net_arch=[16]),
        learning_starts=100,
        buffer_size=10000,
        train_freq=5,
        action_noise=NormalActionNoise(np.zeros(1), 0.1 * np.ones(1)),
    )
    model.learn(total_timesteps=150)
    assert isinstance(model.action_noise, VectorizedActionNoise)
    assert model.action_noise.n_envs == 2


@pytest.mark.parametrize("cls", [DAU, SAC], ids=["DAU", "SAC"])
def test_her_normalization(cls: type) -> None:
    """test_vec_normalize.py::test_her_normalization (SAC there): HER under VecNormalize,
    set_env between a training and an evaluation VecNormalize."""

    class GoalEnv(gym.Env):
        """test_vec_normalize.py's DummyDictEnv: a goal env of random 4-vectors."""

        def __init__(self) -> None:
            box = spaces.Box(low=-20.0, high=20.0, shape=(4,), dtype=np.float32)
            self.observation_space = spaces.Dict(
                {"observation": box, "achieved_goal": box, "desired_goal": box}
            )
            self.action_space = spaces.Box(low=-1, high=1, shape=(3,), dtype=np.float32)

        def reset(self, *, seed: int | None = None, options: dict | None = None) -> Any:
            if seed is not None:
                super().reset(seed=seed)
            return self.observation_space.sample(), {}

        def step(self, action: Any) -> Any:
            obs = self.observation_space.sample()
            reward = self.compute_reward(obs["achieved_goal"], obs["desired_goal"], {})
            return obs, float(reward), np.random.rand() > 0.8, False, {}  # noqa: NPY002

        def compute_reward(self, achieved_goal: Any, desired_goal: Any, _info: Any) -> Any:
            distance = np.linalg.norm(achieved_goal - desired_goal, axis=-1)
            return -(distance > 0).astype(np.float32)

    def make_dict_env() -> gym.Env:
        return Monitor(GoalEnv())

    env = VecNormalize(
        DummyVecEnv([make_dict_env]),
        norm_obs=True,
        norm_reward=True,
        clip_obs=10.0,
        clip_reward=10.0,
    )
    eval_env = VecNormalize(
        DummyVecEnv([make_dict_env]),
        training=False,
        norm_obs=True,
        norm_reward=False,
        clip_obs=10.0,
        clip_reward=10.0,
    )
    model = make(
        cls,
        "MultiInputPolicy",
        env,
        verbose=1,
        learning_starts=100,
        policy_kwargs=dict(net_arch=[16]),
        replay_buffer_kwargs=dict(n_sampled_goal=2),
        replay_buffer_class=HerReplayBuffer,
        seed=2,
    )
    assert model.get_vec_normalize_env() is env
    model.set_env(eval_env)
    assert model.get_vec_normalize_env() is eval_env
    model.learn(total_timesteps=10)
    model.set_env(env)
    model.learn(total_timesteps=150)
    assert isinstance(model.get_vec_normalize_env(), VecNormalize)
