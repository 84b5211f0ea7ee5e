"""The :class:`DAU` algorithm: stable-baselines3's off-policy loop with deep advantage
updating's update (see :mod:`advantage_updating.dau`)."""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any, ClassVar, Literal, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import NStepReplayBuffer, ReplayBuffer
from stable_baselines3.common.noise import ActionNoise, VectorizedActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import (
    GymEnv,
    MaybeCallback,
    PyTorchObs,
    Schedule,
    TrainFreq,
    TrainFrequencyUnit,
)
from stable_baselines3.common.utils import FloatSchedule, get_parameters_by_name, polyak_update
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.td3.policies import Actor

from advantage_updating.dau.policies import (
    CnnPolicy,
    Critic,
    DAUPolicy,
    MlpPolicy,
    MultiInputPolicy,
    ValueNetwork,
)
from advantage_updating.dau.timing import (
    ACTOR_RATE_RATIO,
    OrnsteinUhlenbeckNoise,
    _PerStep,
    _positive,
    _Scaled,
    update_schedule,
)

__all__ = ["DAU"]

SelfDAU = TypeVar("SelfDAU", bound="DAU")

RewardKind = Literal["integral", "rate"]

#: The time steps DAU supports, in seconds: beyond them one second of physical time (the
#: default ``learning_starts``, the rates' unit) is more than 10**6 steps, or one step more
#: than 10**3 seconds (50,000 updates per step at the default rate).
DT_RANGE = (1e-6, 1e3)


def _dt(value: object) -> float:
    """``dt`` in :data:`DT_RANGE`, or an error naming it and the range."""
    dt = _positive("dt", value)
    low, high = DT_RANGE
    if not low <= dt <= high:
        raise ValueError(f"dt must be in [{low:g}, {high:g}] seconds, got {dt:g}")
    return dt


def _rate(name: str, value: object) -> None:
    """A learning rate: a schedule (a callable of the progress remaining), or a real number
    finite and >= 0 (in 1/second: DAU scales it by dt; 0 freezes that network, as SB3
    allows)."""
    if not callable(value):
        _positive(name, value, allow_zero=True)


def _check_args(seed: object, action_noise: object, policy_kwargs: object) -> None:
    """The arguments SB3 passes on unchecked, refused here naming them: otherwise a bad one
    fails later as NumPy's or torch's error, or not at all."""
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
            raise TypeError(f"seed must be an integer or None, got {type(seed).__name__}")
        if not 0 <= int(seed) < 2**32:
            raise ValueError(f"seed must be in [0, 2**32), got {seed!r}")
    if action_noise is not None and not isinstance(action_noise, ActionNoise):
        raise TypeError(
            f"action_noise must be an stable_baselines3 ActionNoise or None, got "
            f"{type(action_noise).__name__}"
        )
    if policy_kwargs is not None and not isinstance(policy_kwargs, Mapping):
        raise TypeError(f"policy_kwargs must be a dict or None, got {type(policy_kwargs).__name__}")


def _count(name: str, value: object, low: int, default_ok: bool = False) -> int | None:
    """``value`` as an int >= ``low`` (None passes when ``default_ok``), or an error naming
    the argument and the range."""
    if value is None and default_ok:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
        none = " or None" if default_ok else ""
        raise ValueError(f"{name} must be an integer >= {low}{none}, got {value!r}")
    return int(value)


def _train_freq(value: object) -> TrainFreq | None:
    """``train_freq`` as SB3 takes it (an int, or a tuple ``(n, "step" | "episode")``, or a
    ``TrainFreq``) with n >= 1, or an error naming it."""
    if value is None:
        return None
    if isinstance(value, TrainFreq):
        freq, unit = value.frequency, value.unit
    else:
        freq, unit = value if isinstance(value, tuple) and len(value) == 2 else (value, "step")
        try:
            unit = TrainFrequencyUnit(unit)
        except ValueError:
            raise ValueError(
                f"the unit of train_freq must be 'step' or 'episode', got {unit!r}"
            ) from None
    if isinstance(freq, bool) or not isinstance(freq, numbers.Integral) or freq < 1:
        raise ValueError(
            "train_freq must be an integer >= 1 or a tuple (n >= 1, 'step' or 'episode'), "
            f"got {value!r}"
        )
    return TrainFreq(int(freq), unit)


def _env_dt(env: VecEnv) -> float | None:
    """The ``dt`` attribute of the (first sub-) environment or one of its wrappers."""
    # has_attr first: a SubprocVecEnv's worker dies on the AttributeError of a get_attr.
    try:
        if not env.has_attr("dt"):
            return None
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
    :param dt: seconds between decisions, in :data:`DT_RANGE` ([1e-6, 1e3]). Default: the
        env's ``dt`` attribute (``env.unwrapped.dt`` or a wrapper's, as ``LQR-v0``,
        Pendulum-v1 and :class:`~advantage_updating.wrappers.TimeStep` have); required when
        it has none, and refused (naming both) when it differs from the env's.
    :param gamma: discount per second of physical time, in (0, 1]; each step discounts by
        gamma**dt.
    :param reward: ``"integral"``: the env's reward is integrated over the step (``LQR-v0``,
        ``TimeStep``); ``"rate"``: it is a reward per second, multiplied by dt here.
    :param learning_rate: the critic's (V and A~) learning rate per second of physical time;
        each gradient step uses ``learning_rate * seconds_per_update``. A float or a
        schedule of the remaining progress, as in SB3.
    :param actor_learning_rate: the actor's, likewise (default: ``learning_rate / 5``, the
        ratio of the authors' README commands, which their code does not apply: an actor
        as fast as the critic chases the early, wrong critic into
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
    :param train_freq, gradient_steps: as in SB3 (``train_freq`` an int, ``(n, "step")``
        or ``(n, "episode")``; ``gradient_steps`` 0 collects without training, -1 makes
        one update per transition collected); given, they override
        ``updates_per_second``, and the learning rates still scale with the physical time
        per update (:attr:`seconds_per_update`). A ``train_freq`` in episodes needs
        ``gradient_steps`` -1 or 0: a fixed number of updates per episode would tie the
        time per update to the episodes' lengths.
    :param learning_starts: environment steps before the first update, an int >= 0
        (default: one second, ceil(1 / dt)). There is no uniform-random warm-up: the policy
        and its noise act from the start.
    :param n_steps: as in SB3: n-step returns over ``n_steps`` environment steps (SB3's
        ``NStepReplayBuffer``), discounted by the step discount gamma**dt; the residual is
        still divided by dt, since only the first action's advantage is not the greedy
        policy's. An ``NStepReplayBuffer`` passed as ``replay_buffer_class`` gets the step
        discount as its ``gamma`` (another ``gamma`` there is refused).
    :param actor_penalty: c >= 0 adds c * mean(z**2) to the actor's loss, z the actor's
        pre-tanh output (one coordinate per action dimension): a pull away from tanh's flat
        tails, where the actor's gradient vanishes and a saturated actor (u = +-1
        everywhere) cannot recover. c is in the units of A~ (a reward per second). Default
        0 (off). The policy's ``layer_norm`` and ``last_layer`` (``policy_kwargs``) are the
        other options against saturation.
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
        train_freq: int | tuple[int, str] | TrainFreq | None = None,
        gradient_steps: int | None = None,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        actor_penalty: float = 0.0,
        _init_setup_model: bool = True,
    ) -> None:
        if isinstance(gamma, bool) or not isinstance(gamma, numbers.Real):
            raise TypeError(f"gamma must be a real number, got {type(gamma).__name__}")
        if not 0.0 < float(gamma) <= 1.0:
            raise ValueError(f"gamma (per second) must be in (0, 1], got {gamma!r}")
        if reward not in ("integral", "rate"):
            raise ValueError(f"reward must be 'integral' or 'rate', got {reward!r}")
        freq = _train_freq(train_freq)
        gradient_steps = _count("gradient_steps", gradient_steps, -1, default_ok=True)
        if freq is not None and freq.unit == TrainFrequencyUnit.EPISODE:
            if gradient_steps is None or gradient_steps > 0:
                raise ValueError(
                    f"train_freq in episodes ({train_freq!r}) needs gradient_steps=-1 (one "
                    "update per transition collected) or 0 (no training): DAU's rates are per "
                    "second of physical time, and a fixed number of updates per episode would "
                    "tie the time per update to the episodes' lengths"
                )
        learning_starts = _count("learning_starts", learning_starts, 0, default_ok=True)
        _count("batch_size", batch_size, 1)
        _count("buffer_size", buffer_size, 1)
        n_steps = _count("n_steps", n_steps, 1)
        _rate("learning_rate", learning_rate)
        if actor_learning_rate is not None:
            _rate("actor_learning_rate", actor_learning_rate)
        _check_args(seed, action_noise, policy_kwargs)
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
            n_steps=n_steps,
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
        self.actor_penalty = _positive("actor_penalty", actor_penalty, allow_zero=True)
        self.updates_per_second = _positive("updates_per_second", updates_per_second)
        env_dt = _env_dt(self.env) if self.env is not None else None
        if dt is not None:
            dt = _dt(dt)
            if env_dt is not None and not math.isclose(env_dt, dt):
                raise ValueError(
                    f"dt={dt:g} is not the env's dt ({env_dt:g}): DAU's rates are set for the "
                    "env's time step (leave dt out to use it, or re-time the env with "
                    "advantage_updating.wrappers.TimeStep)"
                )
        elif env_dt is not None:
            dt = _dt(env_dt)
        self.dt = dt
        if self.dt is not None:
            if freq is None and gradient_steps is None:
                n, gradient_steps = update_schedule(self.dt, self.updates_per_second)
                freq = TrainFreq(n, TrainFrequencyUnit.STEP)
            elif freq is None:
                freq = TrainFreq(1, TrainFrequencyUnit.STEP)
            elif gradient_steps is None:
                n = freq.frequency
                gradient_steps = max(1, round(self.updates_per_second * self.dt * n))
            self.train_freq = freq
            assert gradient_steps is not None
            self.gradient_steps = gradient_steps
            self.learning_starts = (
                math.ceil(1.0 / self.dt) if learning_starts is None else learning_starts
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
        """Physical time per gradient step, per environment: dt * train_freq /
        gradient_steps; with ``gradient_steps=-1`` (one update per transition, as in SB3)
        dt / n_envs; with ``gradient_steps=0`` (no training) that of one update per
        ``train_freq`` steps (or per step, for a ``train_freq`` in episodes)."""
        assert self.dt is not None
        freq = self.train_freq
        if isinstance(freq, TrainFreq):
            steps = freq.frequency if freq.unit == TrainFrequencyUnit.STEP else 1
        else:
            steps = int(freq)
        if self.gradient_steps < 0:
            return self.dt / max(1, int(self.n_envs or 1))
        return self.dt * steps / max(1, self.gradient_steps)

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
        if self.actor_penalty > 0.0 and isinstance(self.action_space, spaces.Discrete):
            raise ValueError(
                f"actor_penalty={self.actor_penalty!r} needs Box actions: with Discrete "
                "actions there is no actor (the policy is argmax A~), leave it at 0"
            )
        self._setup_lr_schedule()  # the actor's schedule, for the policy
        # The policy is built with the actor's schedule and the default optimizer added to
        # the caller's policy_kwargs; self.policy_kwargs stays the caller's (it is saved, and
        # SB3's load compares a policy_kwargs= given to it with the saved one).
        given = self.policy_kwargs
        kwargs = {**given, "actor_lr_schedule": self.actor_lr_schedule}
        if "optimizer_class" not in kwargs:
            kwargs["optimizer_class"] = th.optim.Adam
            kwargs["optimizer_kwargs"] = {
                "betas": (0.0, math.exp(-self.seconds_per_update / self.optimizer_time)),
                **(kwargs.get("optimizer_kwargs") or {}),
            }
        self._setup_n_step_buffer()
        spu = self.seconds_per_update
        self.tau = -math.expm1(-spu / self.target_time) if self.target_time > 0 else 1.0
        self.policy_kwargs = kwargs
        # n_steps is set up above, with the step discount; SB3's set-up would use the
        # discount per second (and warn that a buffer class was given).
        n_steps, self.n_steps = self.n_steps, 1
        try:
            super()._setup_model()  # calls our _setup_lr_schedule
        finally:
            self.policy_kwargs = given
            self.n_steps = n_steps
        self._create_aliases()
        if self.action_noise is None:
            discrete = isinstance(self.action_space, spaces.Discrete)
            size: int | tuple[int, ...] = (
                int(self.action_space.n)  # type: ignore[attr-defined]
                if discrete
                else self.action_space.shape  # type: ignore[assignment]
            )
            std = self.exploration_std
            if std is None:
                std = 1.0 if discrete else 0.3
            self.action_noise = OrnsteinUhlenbeckNoise(size, self.dt, std, self.exploration_time)

    def _setup_n_step_buffer(self) -> None:
        """n-step returns as SB3 sets them up, with the discount per step (gamma**dt),
        not per second: an ``NStepReplayBuffer`` discounts each later reward by its
        ``gamma`` per step."""
        if self.n_steps > 1 and self.replay_buffer_class is None:
            if isinstance(self.observation_space, spaces.Dict):
                raise ValueError(
                    f"n_steps={self.n_steps}: n-step returns are not supported for Dict "
                    "observation spaces (SB3's NStepReplayBuffer takes Box observations)"
                )
            self.replay_buffer_class = NStepReplayBuffer
            self.replay_buffer_kwargs = {**self.replay_buffer_kwargs, "n_steps": self.n_steps}
        cls = self.replay_buffer_class
        if cls is None or not issubclass(cls, NStepReplayBuffer):
            return
        gamma = self.replay_buffer_kwargs.setdefault("gamma", self.step_discount)
        if not math.isclose(gamma, self.step_discount):
            raise ValueError(
                f"replay_buffer_kwargs gamma={gamma!r} is not DAU's discount per step, "
                f"gamma**dt = {self.step_discount!r}: the n-step returns would be discounted "
                "by another horizon than the bootstrap (leave it out to get gamma**dt)"
            )

    def _create_aliases(self) -> None:
        self.actor = self.policy.actor
        self.critic = self.policy.critic
        self.value_target = self.policy.value_target
        # Batch normalization's running statistics, copied into the target as SB3's TD3 and
        # SAC copy their critics' (they are not parameters, so Polyak averaging skips them).
        self._value_bn_stats = get_parameters_by_name(self.critic.value, ["running_"])
        self._target_bn_stats = get_parameters_by_name(self.value_target, ["running_"])

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfDAU],
        path: Any,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfDAU:
        """As SB3's ``load``. The model keeps the dt it was made for: ``dt=`` other than it,
        or an env whose ``dt`` differs from it, is refused (ValueError naming both), as
        :meth:`set_env` refuses such an env. ``train_freq`` and ``gradient_steps`` given
        here are checked as the constructor checks them."""
        dt = kwargs.pop("dt", None)
        if dt is not None:
            dt = _dt(dt)
        if "train_freq" in kwargs:
            kwargs["train_freq"] = _train_freq(kwargs["train_freq"])
        if "gradient_steps" in kwargs:
            kwargs["gradient_steps"] = _count("gradient_steps", kwargs["gradient_steps"], -1)
        if "actor_penalty" in kwargs:
            kwargs["actor_penalty"] = _positive(
                "actor_penalty", kwargs["actor_penalty"], allow_zero=True
            )
        checked = (("learning_starts", 0), ("batch_size", 1), ("buffer_size", 1), ("n_steps", 1))
        for name, low in checked:
            if name in kwargs:
                kwargs[name] = _count(name, kwargs[name], low)
        model = super().load(
            path,
            env=env,
            device=device,
            custom_objects=custom_objects,
            print_system_info=print_system_info,
            force_reset=force_reset,
            **kwargs,
        )
        assert model.dt is not None
        if dt is not None and not math.isclose(dt, model.dt):
            raise ValueError(
                f"dt={dt:g} is not the saved model's dt ({model.dt:g}): a model's rates are "
                "set for its dt (create a new DAU for another dt)"
            )
        env_dt = _env_dt(model.env) if model.env is not None else None
        if env_dt is not None and not math.isclose(env_dt, model.dt):
            raise ValueError(
                f"the env's dt ({env_dt:g}) is not the saved model's dt ({model.dt:g}): a "
                "model's rates are set for its dt (create a new DAU for this env)"
            )
        return model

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
                # n-step returns: the buffer gives gamma**dt to the number of steps taken.
                discounts = g if data.discounts is None else data.discounts
                target = reward + (1.0 - data.dones) * discounts * next_v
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
                if self.actor_penalty > 0.0:
                    z = self._pre_tanh(data.observations)
                    actor_loss = (
                        -self.critic.advantage(data.observations, th.tanh(z)).mean()
                        + self.actor_penalty * (z**2).mean()
                    )
                else:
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
                polyak_update(self._value_bn_stats, self._target_bn_stats, 1.0)

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/critic_loss", float(np.mean(critic_losses)))
        self.logger.record("train/value", float(np.mean(values)))
        self.logger.record("train/advantage", float(np.mean(advantages)))
        if actor_losses:
            self.logger.record("train/actor_loss", float(np.mean(actor_losses)))

    def _pre_tanh(self, obs: PyTorchObs) -> th.Tensor:
        """The actor's output before its tanh (SB3's TD3 actor: ``mu`` ends with Tanh)."""
        assert self.actor is not None
        mu = self.actor.mu
        if not isinstance(mu[-1], th.nn.Tanh):
            raise ValueError(
                "actor_penalty needs an actor whose network ends with a Tanh (SB3's TD3 actor, "
                f"as DAUPolicy builds it), got {type(mu[-1]).__name__}"
            )
        return mu[:-1](self.actor.extract_features(obs, self.actor.features_extractor))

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
