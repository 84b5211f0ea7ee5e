"""Deep advantage updating (DAU) as a stable-baselines3 algorithm.

Tallec, Blier and Ollivier, "Making Deep Q-learning Methods Robust to Time Discretization"
(ICML 2019, arXiv 1901.09732) carry Baird's advantage updating (1994) over to neural
networks: a value network V(s) and an advantage network A(s, a) scaled by 1/dt, so that the
action-dependent part of Q = V + dt A stays O(1) as the time step dt shrinks, where Q itself
(DDPG, DQN) keeps only an O(dt) trace of the action and its policy drowns in approximation
error. With every other dt-dependent quantity (discount, rewards, learning rates, exploration
noise) scaled by dt too, learning per second of physical time does not depend on dt.

Use it as any stable-baselines3 algorithm::

    import gymnasium as gym
    import advantage_updating  # registers LQR-v0
    from advantage_updating.sb3 import DAU

    env = gym.make("advantage_updating/LQR-v0", dt=0.01)
    model = DAU("MlpPolicy", env, gamma=0.9, seed=0)  # dt read from env.unwrapped.dt
    model.learn(total_timesteps=round(60 / 0.01))      # 60 seconds of physical time
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)

The update, for a minibatch of transitions (s, a, R, s', done) from the replay buffer,
with discount g = gamma**dt per step (the paper's eq. 18-19 on the LQR):

    A(s, a)  = A~(s, a) - A~(s, pi(s))       Box actions, pi the actor
             = A~(s, a) - max_b A~(s, b)     Discrete actions
    delta    = [R + (1 - done) g V(s') - V(s)] / dt - A(s, a)
    critic   minimizes mean(delta^2) over the parameters of V and A~
    actor    maximizes mean(A~(s, pi(s))) over the parameters of pi (Box only)

delta is the Bellman residual of V(s) + dt A(s, a) = R + g V(s') divided by dt: a reward
per second, which tends to r + ln(gamma) V + dV/dt as dt -> 0 (Baird's eq. 14), so it and
the logged ``train/critic_loss`` mean the same thing at every dt. R is the reward integrated
over the step (``reward="integral"``, as ``LQR-v0`` and :class:`~advantage_updating.wrappers.
TimeStep` return it) or the reward rate times dt (``reward="rate"``).

Choices, against the authors' code (github.com/ctallec/continuous-rl, ``cdau``/``ddau``:
its algorithm, not its code) and why:

- **Normalization against the current policy** (A~(s, a) - A~(s, pi(s))), as the authors
  do, instead of Baird's separate normalizing update (eq. 13): with a network the
  subtraction makes A(s, pi(s)) = 0 exactly, with no extra rate to tune. Discrete actions
  subtract the maximum, which is the greedy policy's action (eq. 10).
- **Next advantage taken as zero** (the target uses V(s') only), as the authors: with the
  normalization above, the greedy next action has A = 0 by definition.
- **No target network by default** (``target_time=0``), as the authors' DAU (tau = 0):
  V moves by a small step per update, so bootstrapping from the current V is stable, and
  a target network would add a delay to tune. ``target_time`` > 0 gives V a Polyak target
  with that time constant in seconds (per update: 1 - exp(-seconds per update /
  target_time)), so it too
  means the same at every dt. Unlike the authors, time-limit truncations bootstrap
  (stable-baselines3's replay buffer handles them) instead of being dropped.
- **Updates and learning rates per second**: the authors make one gradient step per
  environment step with learning rate lr * dt: 1/dt steps per second, each proportional to
  dt, so that the parameters move at a dt-independent rate. Here the same holds with
  ``updates_per_second`` gradient steps per second of physical time (default 50:
  ``train_freq`` and ``gradient_steps`` follow from dt, e.g. 5 updates every step at
  dt = 0.1, one every 5 steps at dt = 0.004), each with ``learning_rate`` times the
  seconds per update. The parameters then follow the same path per second at every dt, a
  run costs the same compute per second of experience at every dt, and no step grows with
  dt. Measured on LQR-v0 (60 s, rates that learn at dt = 0.01): with the authors' one step
  per environment step, dt = 0.1 learned gains of 0.09 and 0.73 (k1 = 0.905; 600 steps of
  10 times the size); with 50 updates per second 0.83-0.94 over four seeds.
- **Adam without momentum, averaging over physical time**: the squared-gradient average
  spans ``optimizer_time`` seconds (beta2 = exp(-seconds per update / optimizer_time)).
  The authors use RMSprop with alpha = 1 - dt for the same reason; Adam adds the bias
  correction that removes RMSprop's oversized first steps (lr / sqrt(1 - alpha)). Its
  per-parameter normalization also absorbs the different scales of V's gradient (O(1/dt)
  in delta) and A's (O(1)). Pass ``policy_kwargs={"optimizer_class": ...,
  "optimizer_kwargs": ...}`` to choose otherwise.
- **An actor slower than the critic** (``actor_learning_rate`` defaults to 1/5 of
  ``learning_rate``, the authors' ratio of 0.02 to 0.1): an actor as fast as the critic
  follows the first, wrong estimates of A into tanh saturation (u = +-1 everywhere), where
  its gradient vanishes and it never recovers. Measured in the ``deep`` experiment on
  LQR-v0 (60 s, [64, 64] networks, 8 runs at dt = 0.1 to 0.003): 2 runs ended so with
  equal rates, 1 with the slower actor. It remains DAU's failure mode there.
- **Smooth activations** (ELU, not ReLU): the actor climbs dA/da, and a ReLU network's
  A(s, .) is piecewise linear, its maximum on a kink. Measured on LQR-v0 at dt = 0.1:
  ReLU networks whose V and A matched k2 and k3 within 0.5% still put the argmax of A at
  a gain 7% below k1; ELU 3%. (The authors use ReLU with LayerNorm.)
- **Exploration in physical time**: an Ornstein-Uhlenbeck process with stationary std
  ``exploration_std`` and correlation time ``exploration_time`` seconds, stepped exactly
  (n' = n exp(-dt/tau) + std sqrt(1 - exp(-2 dt/tau)) eps), added to the actor's action
  (Box, in the [-1, 1]-scaled action) or to A~(s, .) before the argmax (Discrete, as the
  authors' coherent noise does). Independent noise per step, as in DDPG's usual setting,
  averages out over 1/dt steps and explores less and less as dt shrinks. For the same
  reason there is no uniform-random warm-up: ``learning_starts`` only delays training.
- **gamma per second**: ``gamma`` is the discount over one second; each step discounts by
  gamma**dt (:attr:`DAU.step_discount`).
- Not kept from the authors: their running normalization of observations (use
  SB3's ``VecNormalize``) and LayerNorm layers (SB3's plain MLPs; pass a features
  extractor for more).
"""

from __future__ import annotations

import math
import numbers
from typing import Any, ClassVar, Literal, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise, VectorizedActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BaseModel, BasePolicy
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import (
    BaseFeaturesExtractor,
    CombinedExtractor,
    FlattenExtractor,
    NatureCNN,
    create_mlp,
    get_actor_critic_arch,
)
from stable_baselines3.common.type_aliases import (
    GymEnv,
    MaybeCallback,
    PyTorchObs,
    Schedule,
    TrainFreq,
)
from stable_baselines3.common.utils import FloatSchedule, polyak_update
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.td3.policies import Actor
from torch import nn

__all__ = [
    "DAU",
    "CnnPolicy",
    "DAUPolicy",
    "MlpPolicy",
    "MultiInputPolicy",
    "OrnsteinUhlenbeckNoise",
    "update_schedule",
]

SelfDAU = TypeVar("SelfDAU", bound="DAU")

RewardKind = Literal["integral", "rate"]


def _positive(name: str, value: object, *, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    v = float(value)
    ok = v >= 0.0 if allow_zero else v > 0.0
    if not (ok and math.isfinite(v)):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}, got {value!r}")
    return v


class OrnsteinUhlenbeckNoise(ActionNoise):
    """Ornstein-Uhlenbeck noise stepped exactly every ``dt`` seconds.

    n(t + dt) = n(t) exp(-dt / time) + std sqrt(1 - exp(-2 dt / time)) eps, eps ~ N(0, 1):
    stationary std ``std`` and autocorrelation exp(-|t| / time) in physical time at every
    dt (stable-baselines3's ``OrnsteinUhlenbeckActionNoise`` is the Euler step of the same
    process, whose std drifts with dt). Each episode starts from the stationary
    distribution. Draws come from NumPy's global generator, as SB3's noises do, so that
    the algorithm's ``seed`` fixes them.
    """

    def __init__(self, size: int, dt: float, std: float, time: float) -> None:
        super().__init__()
        self.size = int(size)
        self.dt = _positive("dt", dt)
        self.std = _positive("exploration_std", std, allow_zero=True)
        self.time = _positive("exploration_time", time)
        self._decay = math.exp(-self.dt / self.time)
        self._kick = self.std * math.sqrt(-math.expm1(-2.0 * self.dt / self.time))
        # Drawn at the first call, so that copies (VectorizedActionNoise deep-copies one per
        # env) start from independent draws.
        self._noise: np.ndarray | None = None

    def reset(self) -> None:
        self._noise = None

    def __call__(self) -> np.ndarray:
        # NumPy's global generator on purpose: SB3's set_random_seed seeds it, and each
        # deep copy of this noise must still draw its own numbers.
        eps = np.random.standard_normal(self.size)  # noqa: NPY002
        if self._noise is None:
            self._noise = self.std * eps
        else:
            self._noise = self._decay * self._noise + self._kick * eps
        return self._noise.astype(np.float32)

    def __repr__(self) -> str:
        return (
            f"OrnsteinUhlenbeckNoise(size={self.size}, dt={self.dt}, std={self.std}, "
            f"time={self.time})"
        )


class _PerStep:
    """A learning-rate schedule per second of physical time, as a schedule per gradient
    step of ``seconds`` seconds."""

    def __init__(self, schedule: Schedule, seconds: float) -> None:
        self.schedule = schedule
        self.seconds = seconds

    def __call__(self, progress_remaining: float) -> float:
        return float(self.schedule(progress_remaining)) * self.seconds


class _Scaled:
    """A schedule times a constant."""

    def __init__(self, schedule: Schedule, factor: float) -> None:
        self.schedule = schedule
        self.factor = factor

    def __call__(self, progress_remaining: float) -> float:
        return float(self.schedule(progress_remaining)) * self.factor


#: The actor's default learning rate relative to the critic's (the authors': 0.02 / 0.1).
ACTOR_RATE_RATIO = 0.2


# -- networks ----------------------------------------------------------------------------


class ValueNetwork(BaseModel):
    """V(s): features -> MLP -> 1."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            features_extractor=features_extractor,
            normalize_images=normalize_images,
        )
        self.v_net = nn.Sequential(*create_mlp(features_dim, 1, net_arch, activation_fn))

    def forward(self, obs: PyTorchObs) -> th.Tensor:
        return self.v_net(self.extract_features(obs, self.features_extractor))


class AdvantageNetwork(BaseModel):
    """The unnormalized advantage A~: A~(s, a) for Box actions (state features and action
    concatenated, as SB3's ``ContinuousCritic``), A~(s, .) over the actions for Discrete."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            features_extractor=features_extractor,
            normalize_images=normalize_images,
        )
        self.discrete = isinstance(action_space, spaces.Discrete)
        if self.discrete:
            n_out, n_in = int(action_space.n), features_dim  # type: ignore[attr-defined]
        else:
            n_out, n_in = 1, features_dim + get_action_dim(action_space)
        layers = create_mlp(n_in, n_out, net_arch, activation_fn)
        self.a_net = nn.Sequential(*layers)

    def forward(self, obs: PyTorchObs, actions: th.Tensor | None = None) -> th.Tensor:
        """A~(s, a), shape (batch, 1); for Discrete without ``actions``, A~(s, .)."""
        features = self.extract_features(obs, self.features_extractor)
        if self.discrete:
            scores = self.a_net(features)
            if actions is None:
                return scores
            return scores.gather(1, actions.long().reshape(-1, 1))
        assert actions is not None, "Box actions: A~(s, a) needs the actions"
        return self.a_net(th.cat([features, actions], dim=1))


class Critic(nn.Module):
    """V and A~, each with its own features extractor, trained together by one optimizer."""

    optimizer: th.optim.Optimizer

    def __init__(self, value: ValueNetwork, advantage: AdvantageNetwork) -> None:
        super().__init__()
        self.value = value
        self.advantage = advantage

    def set_training_mode(self, mode: bool) -> None:
        self.train(mode)


class DAUPolicy(BasePolicy):
    """Networks of :class:`DAU`: the value V(s), the unnormalized advantage A~ and, for Box
    actions, the deterministic actor pi(s) (SB3's TD3 actor: an MLP with tanh output).

    For Discrete actions the policy is argmax_a A~(s, a) and there is no actor.

    :param net_arch: hidden layers, a list for all networks or ``dict(pi=[...], qf=[...])``
        (``qf`` for V and A~); default [64, 64] for vector observations.
    :param optimizer_class, optimizer_kwargs: the optimizer of every network; the
        algorithm passes its own default (see :class:`DAU`).
    """

    actor: Actor | None
    critic: Critic
    value_target: ValueNetwork

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ELU,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        actor_lr_schedule: Schedule | None = None,
    ) -> None:
        discrete = isinstance(action_space, spaces.Discrete)
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class,
            features_extractor_kwargs,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            squash_output=not discrete,
            normalize_images=normalize_images,
        )
        if net_arch is None:
            net_arch = [256, 256] if features_extractor_class == NatureCNN else [64, 64]
        actor_arch, critic_arch = get_actor_critic_arch(net_arch)
        self.net_arch = net_arch
        self.activation_fn = activation_fn
        self.discrete = discrete
        self._actor_arch = actor_arch
        self._critic_arch = critic_arch
        self.actor_lr_schedule = actor_lr_schedule
        self._build(lr_schedule)

    def _net_kwargs(self, arch: list[int]) -> dict[str, Any]:
        extractor = self.make_features_extractor()
        return dict(
            observation_space=self.observation_space,
            action_space=self.action_space,
            net_arch=arch,
            features_extractor=extractor,
            features_dim=extractor.features_dim,
            activation_fn=self.activation_fn,
            normalize_images=self.normalize_images,
        )

    def _build(self, lr_schedule: Schedule) -> None:
        self.critic = Critic(
            ValueNetwork(**self._net_kwargs(self._critic_arch)),
            AdvantageNetwork(**self._net_kwargs(self._critic_arch)),
        ).to(self.device)
        self.critic.optimizer = self.optimizer_class(
            self.critic.parameters(),
            lr=lr_schedule(1),  # type: ignore[call-arg]
            **self.optimizer_kwargs,
        )
        self.value_target = ValueNetwork(**self._net_kwargs(self._critic_arch)).to(self.device)
        self.value_target.load_state_dict(self.critic.value.state_dict())
        self.value_target.set_training_mode(False)
        if self.discrete:
            self.actor = None
        else:
            actor_schedule = self.actor_lr_schedule or lr_schedule
            self.actor = Actor(**self._net_kwargs(self._actor_arch)).to(self.device)  # type: ignore[arg-type]
            self.actor.optimizer = self.optimizer_class(
                self.actor.parameters(),
                lr=actor_schedule(1),  # type: ignore[call-arg]
                **self.optimizer_kwargs,
            )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                net_arch=self.net_arch,
                activation_fn=self.activation_fn,
                lr_schedule=self._dummy_schedule,
                optimizer_class=self.optimizer_class,
                optimizer_kwargs=self.optimizer_kwargs,
                features_extractor_class=self.features_extractor_class,
                features_extractor_kwargs=self.features_extractor_kwargs,
            )
        )
        return data

    def advantage_scores(self, obs: PyTorchObs) -> th.Tensor:
        """A~(s, .) over the actions (Discrete only)."""
        return self.critic.advantage(obs)

    def greedy_action(self, obs: PyTorchObs) -> th.Tensor:
        """pi(s): the actor's action (Box, in [-1, 1]) or argmax A~ (Discrete)."""
        if self.actor is None:
            return self.advantage_scores(obs).argmax(dim=1).reshape(-1)
        return self.actor(obs)

    def forward(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        # The policy is deterministic; exploration noise is the algorithm's.
        return self.greedy_action(observation)

    def set_training_mode(self, mode: bool) -> None:
        self.critic.set_training_mode(mode)
        if self.actor is not None:
            self.actor.set_training_mode(mode)
        self.training = mode


MlpPolicy = DAUPolicy


class CnnPolicy(DAUPolicy):
    """:class:`DAUPolicy` with SB3's NatureCNN features extractor, for images."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", NatureCNN)
        super().__init__(*args, **kwargs)


class MultiInputPolicy(DAUPolicy):
    """:class:`DAUPolicy` with SB3's CombinedExtractor, for Dict observations."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", CombinedExtractor)
        super().__init__(*args, **kwargs)


# -- the algorithm -----------------------------------------------------------------------


def update_schedule(dt: float, updates_per_second: float) -> tuple[int, int]:
    """(train_freq, gradient_steps) closest to ``updates_per_second`` gradient steps per
    second at time step ``dt``: several updates per step when dt is large, one update
    every few steps when it is small."""
    per_step = _positive("updates_per_second", updates_per_second) * _positive("dt", dt)
    if per_step >= 1.0:
        return 1, round(per_step)
    return max(1, round(1.0 / per_step)), 1


def _env_dt(env: VecEnv) -> float | None:
    """The ``dt`` attribute of the (first sub-) environment or one of its wrappers."""
    try:
        values = env.get_attr("dt", indices=[0])
    except AttributeError:
        return None
    value = values[0] if values else None
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return float(value)
    return None


class DAU(OffPolicyAlgorithm):
    """Deep advantage updating (Tallec, Blier and Ollivier 2019): V and A networks with A
    scaled by 1/dt, every rate stated per second of physical time, so that one set of
    hyperparameters learns alike at every time step dt. See the module docstring for the
    update and the choices behind it.

    :param policy: ``"MlpPolicy"``, ``"CnnPolicy"``, ``"MultiInputPolicy"`` or a
        :class:`DAUPolicy` subclass.
    :param env: the environment (or its id); Box or Discrete actions, any number of envs.
    :param dt: seconds between decisions. Default: the env's ``dt`` attribute
        (``env.unwrapped.dt`` or a wrapper's, as ``LQR-v0``, Pendulum-v1 and
        :class:`~advantage_updating.wrappers.TimeStep` have); required when it has none.
    :param gamma: discount per second of physical time, in (0, 1]; each step discounts by
        gamma**dt.
    :param reward: ``"integral"``: the env's reward is integrated over the step (``LQR-v0``,
        ``TimeStep``); ``"rate"``: it is a reward per second, multiplied by dt here.
    :param learning_rate: the critic's (V and A~) learning rate per second of physical time;
        each gradient step uses ``learning_rate * seconds_per_update``. A float or a
        schedule of the remaining progress, as in SB3.
    :param actor_learning_rate: the actor's, likewise (default: ``learning_rate / 5``, the
        authors' ratio: an actor as fast as the critic chases the early, wrong critic into
        tanh saturation, where its gradient vanishes for good).
    :param updates_per_second: gradient steps per second of physical time (sets
        ``train_freq`` and ``gradient_steps`` when they are not given).
    :param optimizer_time: seconds over which the default optimizer (Adam without
        momentum) averages squared gradients.
    :param exploration_std: stationary std of the Ornstein-Uhlenbeck exploration noise, in
        the [-1, 1]-scaled action (Box, default 0.3) or in units of A, a reward per second
        (Discrete, default 1.0).
    :param exploration_time: its correlation time in seconds.
    :param action_noise: an SB3 ``ActionNoise`` instead of the default noise above.
    :param target_time: time constant in seconds of V's target network; 0 (default): no
        target network, bootstrap from the current V.
    :param train_freq, gradient_steps: as in SB3 (environment steps only); given, they
        override ``updates_per_second``, and the learning rates still scale with the
        physical time per update, dt * train_freq / gradient_steps.
    :param learning_starts: environment steps before the first update (default: one second,
        ceil(1 / dt)). There is no uniform-random warm-up: the policy and its noise act
        from the start.
    :param buffer_size, batch_size, replay_buffer_class, replay_buffer_kwargs,
        optimize_memory_usage, stats_window_size, tensorboard_log, policy_kwargs, verbose,
        seed, device: as in SB3's off-policy algorithms.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    policy: DAUPolicy
    actor: Actor | None
    critic: Critic
    value_target: ValueNetwork

    def __init__(
        self,
        policy: str | type[DAUPolicy],
        env: GymEnv | str,
        dt: float | None = None,
        gamma: float = 0.9,
        reward: RewardKind = "integral",
        learning_rate: float | Schedule = 0.1,
        actor_learning_rate: float | Schedule | None = None,
        optimizer_time: float = 1.0,
        exploration_std: float | None = None,
        exploration_time: float = 0.3,
        target_time: float = 0.0,
        buffer_size: int = 1_000_000,
        updates_per_second: float = 50.0,
        learning_starts: int | None = None,
        batch_size: int = 256,
        train_freq: int | None = None,
        gradient_steps: int | None = None,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        if isinstance(gamma, bool) or not isinstance(gamma, numbers.Real):
            raise TypeError(f"gamma must be a real number, got {type(gamma).__name__}")
        if not 0.0 < float(gamma) <= 1.0:
            raise ValueError(f"gamma (per second) must be in (0, 1], got {gamma!r}")
        if reward not in ("integral", "rate"):
            raise ValueError(f"reward must be 'integral' or 'rate', got {reward!r}")
        for name, value in (("train_freq", train_freq), ("gradient_steps", gradient_steps)):
            if value is not None and (
                isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1
            ):
                raise ValueError(
                    f"{name} must be None or an int >= 1 (environment steps; DAU's rates are "
                    f"per second, so episodes and -1 are not accepted), got {value!r}"
                )
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size,
            0,  # learning_starts, train_freq, gradient_steps, tau: set below from dt
            batch_size,
            0.0,
            float(gamma),
            1,
            1,
            action_noise=action_noise,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            # A copy: _setup_model adds the optimizer's settings, not to the caller's dict.
            policy_kwargs=None if policy_kwargs is None else dict(policy_kwargs),
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            supported_action_spaces=(spaces.Box, spaces.Discrete),
            support_multi_env=True,
        )
        self.reward = reward
        self.actor_learning_rate = actor_learning_rate
        self.optimizer_time = _positive("optimizer_time", optimizer_time)
        self.exploration_std = (
            None
            if exploration_std is None
            else _positive("exploration_std", exploration_std, allow_zero=True)
        )
        self.exploration_time = _positive("exploration_time", exploration_time)
        self.target_time = _positive("target_time", target_time, allow_zero=True)
        self.updates_per_second = _positive("updates_per_second", updates_per_second)
        env_dt = _env_dt(self.env) if self.env is not None else None
        if dt is None:
            dt = env_dt
        self.dt = None if dt is None else _positive("dt", dt)
        if self.dt is not None:
            if train_freq is None and gradient_steps is None:
                train_freq, gradient_steps = update_schedule(self.dt, self.updates_per_second)
            elif train_freq is None:
                train_freq = 1
            elif gradient_steps is None:
                gradient_steps = max(1, round(self.updates_per_second * self.dt * train_freq))
            self.train_freq = int(train_freq)
            self.gradient_steps = int(gradient_steps)
            self.learning_starts = (
                math.ceil(1.0 / self.dt) if learning_starts is None else int(learning_starts)
            )
        if _init_setup_model:
            if self.dt is None:
                raise ValueError(
                    "dt is required: the environment has no `dt` attribute (pass dt=, the "
                    "seconds between decisions, or wrap it in advantage_updating.wrappers."
                    "TimeStep)"
                )
            self._setup_model()

    # -- set-up -----------------------------------------------------------------------

    @property
    def step_discount(self) -> float:
        """gamma**dt: the discount per step."""
        assert self.dt is not None
        return float(self.gamma) ** self.dt

    @property
    def seconds_per_update(self) -> float:
        """Physical time per gradient step: dt * train_freq / gradient_steps."""
        assert self.dt is not None
        freq = self.train_freq
        if isinstance(freq, TrainFreq):
            freq = freq.frequency
        return self.dt * int(freq) / self.gradient_steps

    def _setup_lr_schedule(self) -> None:
        step = self.seconds_per_update
        self.lr_schedule = _PerStep(FloatSchedule(self.learning_rate), step)
        if self.actor_learning_rate is None:
            critic = FloatSchedule(self.learning_rate)
            actor: Schedule = _Scaled(critic, ACTOR_RATE_RATIO)
        else:
            actor = FloatSchedule(self.actor_learning_rate)
        self.actor_lr_schedule = _PerStep(actor, step)

    def _setup_model(self) -> None:
        assert self.dt is not None
        self._setup_lr_schedule()  # the actor's schedule, for the policy
        kwargs = self.policy_kwargs
        kwargs["actor_lr_schedule"] = self.actor_lr_schedule
        if "optimizer_class" not in kwargs:
            kwargs["optimizer_class"] = th.optim.Adam
            kwargs["optimizer_kwargs"] = {
                "betas": (0.0, math.exp(-self.seconds_per_update / self.optimizer_time)),
                **(kwargs.get("optimizer_kwargs") or {}),
            }
        spu = self.seconds_per_update
        self.tau = -math.expm1(-spu / self.target_time) if self.target_time > 0 else 1.0
        super()._setup_model()  # calls our _setup_lr_schedule
        del kwargs["actor_lr_schedule"]  # a callable, not a constructor argument to save
        self._create_aliases()
        if self.action_noise is None:
            discrete = isinstance(self.action_space, spaces.Discrete)
            size = (
                int(self.action_space.n)  # type: ignore[attr-defined]
                if discrete
                else get_action_dim(self.action_space)
            )
            std = self.exploration_std
            if std is None:
                std = 1.0 if discrete else 0.3
            self.action_noise = OrnsteinUhlenbeckNoise(size, self.dt, std, self.exploration_time)

    def _create_aliases(self) -> None:
        self.actor = self.policy.actor
        self.critic = self.policy.critic
        self.value_target = self.policy.value_target

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """As SB3's, and the new env's ``dt`` (when it has one) must be the model's."""
        env = self._wrap_env(env, self.verbose)
        env_dt = _env_dt(env)
        if env_dt is not None and self.dt is not None and not math.isclose(env_dt, self.dt):
            raise ValueError(
                f"the env's dt ({env_dt:g}) is not the model's dt ({self.dt:g}); a model's "
                "rates are set for its dt: create a new DAU for this env"
            )
        super().set_env(env, force_reset=force_reset)
        assert self.env is not None
        if isinstance(self.action_noise, VectorizedActionNoise) and (
            len(self.action_noise.noises) != self.env.num_envs
        ):
            self.action_noise = self.action_noise.base_noise

    # -- acting -----------------------------------------------------------------------

    def _sample_action(
        self,
        learning_starts: int,
        action_noise: ActionNoise | None = None,
        n_envs: int = 1,
    ) -> tuple[np.ndarray, np.ndarray]:
        assert self._last_obs is not None, "self._last_obs was not set"
        if isinstance(self.action_space, spaces.Box):
            unscaled, _ = self.predict(self._last_obs, deterministic=True)
            scaled = self.policy.scale_action(unscaled)
            if action_noise is not None:
                scaled = np.clip(scaled + action_noise(), -1, 1)
            return self.policy.unscale_action(scaled), scaled
        # Discrete: argmax of A~ plus the noise, per env.
        self.policy.set_training_mode(False)
        obs, _ = self.policy.obs_to_tensor(self._last_obs)
        with th.no_grad():
            scores = self.policy.advantage_scores(obs).cpu().numpy()
        if action_noise is not None:
            scores = scores + np.reshape(action_noise(), (-1, scores.shape[1]))
        action = scores.argmax(axis=1)
        return action, action

    # -- learning ---------------------------------------------------------------------

    def train(self, gradient_steps: int, batch_size: int = 256) -> None:
        assert self.dt is not None and self.replay_buffer is not None
        self.policy.set_training_mode(True)
        optimizers = [self.critic.optimizer]
        self._update_learning_rate(self.critic.optimizer)
        if self.actor is not None:
            optimizers.append(self.actor.optimizer)
            lr = self.actor_lr_schedule(self._current_progress_remaining)
            for group in self.actor.optimizer.param_groups:
                group["lr"] = lr
        dt, g = self.dt, self.step_discount
        critic_losses, actor_losses, values, advantages = [], [], [], []
        for _ in range(gradient_steps):
            self._n_updates += 1
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            reward = data.rewards if self.reward == "integral" else data.rewards * dt
            with th.no_grad():
                next_v = self._target_value(data.next_observations)
                target = reward + (1.0 - data.dones) * g * next_v
                if self.actor is not None:
                    greedy = self.actor(data.observations)
            v = self.critic.value(data.observations)
            if self.actor is None:
                scores = self.critic.advantage(data.observations)
                adv = scores.gather(1, data.actions.long()) - scores.max(dim=1, keepdim=True)[0]
            else:
                adv = self.critic.advantage(data.observations, data.actions) - (
                    self.critic.advantage(data.observations, greedy)
                )
            delta = (target - v) / dt - adv
            critic_loss = (delta**2).mean()
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()
            critic_losses.append(critic_loss.item())
            values.append(v.mean().item())
            advantages.append(adv.mean().item())

            if self.actor is not None:
                # Maximize A~(s, pi(s)): the advantage's gradient in the action, through pi.
                actor_loss = -self.critic.advantage(
                    data.observations, self.actor(data.observations)
                ).mean()
                self.actor.optimizer.zero_grad()
                actor_loss.backward()
                self.actor.optimizer.step()
                actor_losses.append(actor_loss.item())

            if self.tau < 1.0:
                polyak_update(
                    self.critic.value.parameters(), self.value_target.parameters(), self.tau
                )

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/critic_loss", float(np.mean(critic_losses)))
        self.logger.record("train/value", float(np.mean(values)))
        self.logger.record("train/advantage", float(np.mean(advantages)))
        if actor_losses:
            self.logger.record("train/actor_loss", float(np.mean(actor_losses)))

    def _target_value(self, obs: PyTorchObs) -> th.Tensor:
        # Without a target network (tau = 1) the target is the current V itself.
        return (self.value_target if self.tau < 1.0 else self.critic.value)(obs)

    def learn(
        self: SelfDAU,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "DAU",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfDAU:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "actor", "critic", "value_target"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts = ["policy", "critic.optimizer"]
        if self.policy.actor is not None:
            state_dicts.append("actor.optimizer")
        return state_dicts, []
