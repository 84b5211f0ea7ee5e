"""Any linear quadratic problem as a gymnasium environment, single and vectorized.

:class:`LinearQuadraticEnv` is :class:`~advantage_updating.LQREnv` for a
:class:`~advantage_updating.LinearQuadratic` system of any dimension, and
:class:`LinearQuadraticVectorEnv` is ``num_envs`` of them stepped in one Rust call, matching
gymnasium's :class:`~gymnasium.vector.SyncVectorEnv` number for number. The state machines
(exact step and reward, time limit, randomness) are
:class:`advantage_updating._core.LinearQuadraticEnvCore` and
:class:`~advantage_updating._core.LinearQuadraticVectorEnvCore`.
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from advantage_updating._core import (
    LinearQuadratic,
    LinearQuadraticEnvCore,
    LinearQuadraticVectorEnvCore,
)
from advantage_updating.env import _SEED_LIMIT, _float32_bound, _frame, _real, _seed64
from advantage_updating.vector import _MAX_ENVS, _autoreset_mode

__all__ = ["LinearQuadraticEnv", "LinearQuadraticVectorEnv"]

PRESETS = ("paper", "double_integrator", "random")


def _int_or_none(name: str, value: object) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an int or None, got {type(value).__name__}")
    return int(value)


def make_system(
    system: str | LinearQuadratic,
    dt: float | None,
    gamma: float | None,
    n_states: int | None,
    n_actions: int | None,
    system_seed: int | None,
) -> LinearQuadratic:
    """The environment's system: a :class:`LinearQuadratic` as given, or a named preset
    ("paper", "double_integrator", or "random" with ``n_states``, ``n_actions`` and
    ``system_seed``) at ``dt`` (default 0.03) and ``gamma`` (default 0.9)."""
    if isinstance(system, LinearQuadratic):
        given = {
            "dt": dt,
            "gamma": gamma,
            "n_states": n_states,
            "n_actions": n_actions,
            "system_seed": system_seed,
        }
        extra = sorted(k for k, v in given.items() if v is not None)
        if extra:
            raise ValueError(
                f"{', '.join(extra)} cannot be given with a LinearQuadratic system, which "
                "has its own (build it with the values you want)"
            )
        return system
    if not isinstance(system, str):
        raise TypeError(
            f"system must be a LinearQuadratic or one of {list(PRESETS)}, "
            f"got {type(system).__name__}"
        )
    dt = 0.03 if dt is None else _real("dt", dt)
    gamma = 0.9 if gamma is None else _real("gamma", gamma)
    n_states = _int_or_none("n_states", n_states)
    n_actions = _int_or_none("n_actions", n_actions)
    seed = _int_or_none("system_seed", system_seed)
    if system == "random":
        if n_states is None or n_actions is None:
            raise ValueError("system='random' needs n_states and n_actions")
        for name, v in (("n_states", n_states), ("n_actions", n_actions)):
            if v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v}")
        return LinearQuadratic.preset(
            "random",
            dt=dt,
            gamma=gamma,
            n_states=n_states,
            n_actions=n_actions,
            seed=0 if seed is None else _seed64(seed),
        )
    if system not in PRESETS:
        raise ValueError(f"unknown system {system!r}; the presets are {list(PRESETS)}")
    if n_states is not None or n_actions is not None or seed is not None:
        raise ValueError(
            f"n_states, n_actions and system_seed are for system='random', not {system!r}"
        )
    return LinearQuadratic.preset(system, dt=dt, gamma=gamma)


def _init_range(init_range: object) -> tuple[float, float]:
    try:
        low, high = init_range  # type: ignore[misc]
    except (TypeError, ValueError):
        raise TypeError(f"init_range must be a pair (low, high), got {init_range!r}") from None
    return _real("init_range[0]", low), _real("init_range[1]", high)


def _render(x: np.ndarray, x_bound: float) -> np.ndarray:
    """One track per state coordinate, stacked."""
    return np.concatenate([_frame(float(v), x_bound) for v in x], axis=0)


class _Problem:
    """The problem's properties, read from the Rust core ``self._core``."""

    _core: LinearQuadraticEnvCore | LinearQuadraticVectorEnvCore

    @property
    def system(self) -> LinearQuadratic:
        """The system, with its exact one-step model and optimal solution (K, P, S)."""
        return self._system

    @property
    def dt(self) -> float:
        return self._system.dt

    @property
    def gamma(self) -> float:
        return self._system.gamma

    @property
    def reward_noise_std(self) -> float:
        return self._core.reward_noise_std

    @property
    def step_discount(self) -> float:
        """gamma**dt: the discount per step, the ``gamma`` to give a discrete-time agent."""
        return self._system.step_discount

    @property
    def max_episode_steps(self) -> int | None:
        """Steps per episode, ``ceil(episode_time / dt)``, or ``None`` without a limit."""
        return self._core.max_episode_steps

    @property
    def x_bound(self) -> float:
        return self._core.x_bound


class LinearQuadraticEnv(_Problem, gymnasium.Env[np.ndarray, np.ndarray]):
    """A linear system with a quadratic reward, sampled every ``dt`` seconds.

    dx/dt = A x + B u with the action held for ``dt`` seconds, so one step is exactly
    x' = Ad x + Bd u; the reward is the exact discounted integral R_dt(x, u) = -z'Wz of
    r = -(x'Qx + 2x'Nu + u'Ru) over the step (eq. 18), plus Gaussian noise of std
    ``reward_noise_std``. The return Sum_i (gamma^dt)^i R_i (eq. 19) is what V*(x) = -x'Px
    measures: discount with :attr:`step_discount`.

    Args:
        system: a :class:`~advantage_updating.LinearQuadratic`, or a preset name:
            ``"paper"`` (the paper's 1-D system), ``"double_integrator"`` (n = 2, m = 1) or
            ``"random"`` (a seeded random stabilizable system; give ``n_states``,
            ``n_actions`` and ``system_seed``).
        dt, gamma: for a preset (default 0.03 and 0.9); a ``LinearQuadratic`` has its own.
        reward_noise_std: std of the Gaussian noise added to each reward.
        init_range: ``reset`` draws every coordinate of x uniformly from this interval.
        episode_time: episodes are truncated after ``ceil(episode_time / dt)`` steps;
            ``None`` never truncates.
        x_bound: the observation space is the float32 box [-x_bound, x_bound]^n. By default
            it bounds every state reachable within an episode (from the initial box under
            actions in [-1, 1]^m, by the step map's powers: exact for the paper's system),
            so a time-limited episode can never leave it; an open-loop unstable system may
            need an explicit one. Leaving it terminates the episode, with the observation
            clipped and the true state in ``info["x"]``. Without a time limit the default
            is 100.
        render_mode: ``None`` or ``"rgb_array"`` (one track per coordinate).

    Actions are float32 arrays of shape (m,), each coordinate clipped to [-1, 1]; all
    randomness (initial states, reward noise) comes from one Xoshiro256++ stream in Rust,
    seeded by ``reset(seed=...)``; ``reset(options={"x0": x})`` starts from a given state.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        system: str | LinearQuadratic = "double_integrator",
        dt: float | None = None,
        gamma: float | None = None,
        *,
        n_states: int | None = None,
        n_actions: int | None = None,
        system_seed: int | None = None,
        reward_noise_std: float = 0.0,
        init_range: tuple[float, float] = (-1.0, 1.0),
        episode_time: float | None = 10.0,
        x_bound: float | None = None,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        self._system = make_system(system, dt, gamma, n_states, n_actions, system_seed)
        low, high = _init_range(init_range)
        self._core = LinearQuadraticEnvCore(
            self._system,
            _real("reward_noise_std", reward_noise_std),
            low,
            high,
            None if episode_time is None else _real("episode_time", episode_time),
            None if x_bound is None else _real("x_bound", x_bound),
            0,
        )
        n, m = self._system.n_states, self._system.n_actions
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self._system.dt))}
        bound = _float32_bound(self._core.x_bound)
        self.observation_space = spaces.Box(-bound, bound, shape=(n,), dtype=np.float32)
        self._obs_bound = float(bound)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(m,), dtype=np.float32)
        self._seeded = False
        self._needs_reset = True

    @property
    def state(self) -> np.ndarray:
        """The current state x in float64 (observations are float32)."""
        return self._core.x

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None:
            seed = _seed64(seed)
        super().reset(seed=seed)
        if seed is not None:
            self._core.seed(seed)
        elif not self._seeded:
            self._core.seed(int(self.np_random.integers(0, 2**63)))
        self._seeded = True
        x0 = None
        if options:
            unknown = set(options) - {"x0"}
            if unknown:
                raise ValueError(
                    f"unknown reset options {sorted(unknown)}; the accepted option is 'x0'"
                )
            if options.get("x0") is not None:
                x0 = _state_row(options["x0"], self._system.n_states)
        x = self._core.reset(None if x0 is None else x0.tolist())
        self._needs_reset = False
        return self._observation(x), {"x": x}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise ResetNeeded("call reset() before step(), and again after an episode ends")
        u = _action_row(action, self._system.n_actions)
        x, reward, terminated, truncated = self._core.step(u)
        if terminated or truncated:
            self._needs_reset = True
        return self._observation(x), reward, terminated, truncated, {"x": x}

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        return _render(self._core.x, self._core.x_bound)

    def _observation(self, x: np.ndarray) -> np.ndarray:
        b = self._obs_bound
        return np.clip(x, -b, b).astype(np.float32)


def _state_row(x0: object, n: int) -> np.ndarray:
    a = np.asarray(x0)
    if a.dtype.kind not in "fiu":
        raise TypeError(f"options['x0'] must be a real array of shape ({n},), got {a.dtype}")
    if a.shape != (n,):
        raise ValueError(f"options['x0'] must have shape ({n},), got shape {a.shape}")
    a = a.astype(np.float64)
    if not np.isfinite(a).all():
        raise ValueError("options['x0'] must be finite, but it contains NaN or inf")
    return a


def _action_row(action: object, m: int) -> np.ndarray:
    a = action if isinstance(action, np.ndarray) else np.asarray(action)
    if a.dtype.kind not in "fiu":
        raise TypeError(f"action must be a real number array, got dtype {a.dtype}")
    if a.shape != (m,) and not (m == 1 and a.shape == ()):
        raise ValueError(f"action must have shape ({m},), got shape {a.shape}")
    return np.ascontiguousarray(a.reshape(m), dtype=np.float64)


class LinearQuadraticVectorEnv(_Problem, VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """``num_envs`` independent copies of :class:`LinearQuadraticEnv`, stepped in one call.

    The arguments are :class:`LinearQuadraticEnv`'s, plus ``num_envs``, ``max_episode_steps``
    (a step limit on top of ``episode_time``'s, as ``gymnasium.make(...,
    max_episode_steps=n)`` adds a ``TimeLimit``) and ``autoreset_mode``
    (:class:`gymnasium.vector.AutoresetMode`: ``NEXT_STEP``, ``SAME_STEP`` or ``DISABLED``,
    with exactly :class:`~gymnasium.vector.SyncVectorEnv`'s semantics).

    Observations are float32 arrays (num_envs, n), rewards float64 and flags bool arrays
    (num_envs,), ``info["x"]`` the float64 states (num_envs, n); actions have shape
    (num_envs, m) (or (num_envs,) when m = 1). ``reset(seed=s)`` seeds sub-environment i
    with s + i, so that it reproduces :class:`LinearQuadraticEnv` reset with that seed;
    ``reset`` accepts the options ``"x0"`` (a state, or one row per sub-environment) and
    ``"reset_mask"``.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012 (gymnasium's convention; copied per instance)
        "render_modes": ["rgb_array"],
        "render_fps": 30,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        system: str | LinearQuadratic = "double_integrator",
        dt: float | None = None,
        gamma: float | None = None,
        *,
        n_states: int | None = None,
        n_actions: int | None = None,
        system_seed: int | None = None,
        reward_noise_std: float = 0.0,
        init_range: tuple[float, float] = (-1.0, 1.0),
        episode_time: float | None = 10.0,
        x_bound: float | None = None,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, numbers.Integral):
            raise TypeError(f"num_envs must be an int, got {type(num_envs).__name__}")
        if not 1 <= num_envs <= _MAX_ENVS:
            raise ValueError(f"num_envs must be an integer in [1, 2**32 - 1], got {num_envs}")
        max_steps = _int_or_none("max_episode_steps", max_episode_steps)
        if max_steps is not None and max_steps < 1:
            raise ValueError(
                f"max_episode_steps must be an integer >= 1 or None, got {max_episode_steps}"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        mode = _autoreset_mode(autoreset_mode)
        self._system = make_system(system, dt, gamma, n_states, n_actions, system_seed)
        low, high = _init_range(init_range)
        self._core = LinearQuadraticVectorEnvCore(
            int(num_envs),
            self._system,
            _real("reward_noise_std", reward_noise_std),
            low,
            high,
            None if episode_time is None else _real("episode_time", episode_time),
            None if x_bound is None else _real("x_bound", x_bound),
            max_steps,
            mode.value,
            0,
        )
        n, m = self._system.n_states, self._system.n_actions
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.autoreset_mode = mode
        self.metadata = {
            **self.metadata,
            "render_fps": max(1, round(1.0 / self._system.dt)),
            "autoreset_mode": mode,
        }
        bound = np.float32(self._core.obs_bound)
        self.single_observation_space = spaces.Box(-bound, bound, shape=(n,), dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(m,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._seeded = np.zeros(self.num_envs, dtype=np.bool_)

    @property
    def state(self) -> np.ndarray:
        """The current states of all sub-environments in float64, (num_envs, n)."""
        return self._core.x

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        n = self.num_envs
        seeds = self._seeds(seed)
        mask = None
        x0 = None
        if options:
            unknown = set(options) - {"x0", "reset_mask"}
            if unknown:
                raise ValueError(
                    f"unknown reset options {sorted(unknown)}; "
                    "the accepted options are 'x0' and 'reset_mask'"
                )
            mask = options.get("reset_mask")
            if mask is not None:
                mask = self._reset_mask(mask)
            if options.get("x0") is not None:
                x0 = self._x0(options["x0"])
        if isinstance(seed, numbers.Integral) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
        selected = np.ones(n, dtype=np.bool_) if mask is None else mask
        fresh = selected & ~self._seeded & np.array([s is None for s in seeds])
        seed_values = np.array([0 if s is None else s for s in seeds], dtype=np.uint64)
        if fresh.any():
            seed_values[fresh] = self.np_random.integers(
                0, 2**63, size=int(fresh.sum()), dtype=np.uint64
            )
        given = selected & (np.array([s is not None for s in seeds]) | fresh)
        if x0 is not None:
            # Checked here so that a refused reset leaves the streams unchanged.
            bad = selected & (np.abs(x0) > self._core.x_bound).any(axis=1)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                b = self._core.x_bound
                raise ValueError(
                    f"options['x0'] must be in [-x_bound, x_bound] = [-{b}, {b}] in every "
                    f"coordinate, got {x0[i]} for sub-environment {i}"
                )
        self._core.seed(seed_values, given)
        obs, x = self._core.reset(mask, x0)
        self._seeded |= selected
        if mask is None:
            return obs, {"x": x, "_x": np.ones(n, dtype=np.bool_)}
        return obs, {"x": np.where(mask[:, None], x, 0.0), "_x": mask.copy()}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        obs, x, reward, terminated, truncated, final_obs, final_x = self._core.step(
            self._actions(actions)
        )
        n = self.num_envs
        infos: dict[str, Any] = {"x": x, "_x": np.ones(n, dtype=np.bool_)}
        if final_x is not None:
            done = terminated | truncated
            if done.any():
                # SyncVectorEnv's SAME_STEP convention: the last observation of each
                # finished episode in an object array, its info in "final_info".
                ended = np.flatnonzero(done)
                objs = np.full(n, None, dtype=object)
                for i in ended:
                    objs[i] = final_obs[i]
                fx = np.zeros_like(final_x)
                fx[ended] = final_x[ended]
                infos["final_obs"] = objs
                infos["_final_obs"] = done
                infos["final_info"] = {"x": fx, "_x": done.copy()}
                infos["_final_info"] = done.copy()
        return obs, reward, terminated, truncated, infos

    def render(self) -> tuple[np.ndarray | None, ...]:
        """One frame per sub-environment (``None`` each without ``render_mode``)."""
        if self.render_mode != "rgb_array":
            return (None,) * self.num_envs
        b = self._core.x_bound
        return tuple(_render(x, b) for x in self._core.x)

    def _actions(self, actions: object) -> np.ndarray:
        a = actions if isinstance(actions, np.ndarray) else np.asarray(actions)
        if a.dtype.kind not in "fiu":
            raise TypeError(f"actions must be a real number array, got dtype {a.dtype}")
        n, m = self.num_envs, self._system.n_actions
        if a.shape != (n, m) and not (m == 1 and a.shape == (n,)):
            raise ValueError(f"actions must have shape ({n}, {m}), got shape {a.shape}")
        a = a.reshape(n, m)
        if a.dtype == np.float32 or a.dtype == np.float64:
            return np.ascontiguousarray(a)
        return np.ascontiguousarray(a, dtype=np.float64)

    def _seeds(self, seed: object) -> list[int | None]:
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, numbers.Integral) and not isinstance(seed, bool):
            s = _seed64(seed)
            if s + n > _SEED_LIMIT:
                raise ValueError(
                    f"seed + num_envs - 1 must be < 2**64 (env i gets seed + i), got seed={s}"
                )
            return [s + i for i in range(n)]
        if isinstance(seed, (str, bytes)) or not isinstance(seed, Sequence | np.ndarray):
            raise TypeError(
                f"seed must be an int, a list of num_envs ints or None, or None, "
                f"got {type(seed).__name__}"
            )
        if len(seed) != n:
            raise ValueError(
                "If seeds are passed as a list the length must match "
                f"num_envs={n} but got length={len(seed)}."
            )
        return [None if s is None else _seed64(s) for s in seed]

    def _reset_mask(self, mask: object) -> np.ndarray:
        n = self.num_envs
        if not isinstance(mask, np.ndarray):
            raise TypeError(f"`options['reset_mask']` must be a numpy array, got {type(mask)}")
        if mask.shape != (n,):
            raise ValueError(f"`options['reset_mask']` must have shape `({n},)`, got {mask.shape}")
        if mask.dtype != np.bool_:
            raise TypeError(f"`options['reset_mask']` must have `dtype=np.bool_`, got {mask.dtype}")
        if not mask.any():
            raise ValueError(
                "`options['reset_mask']` must contain a boolean array with at least one True "
                f"value, got reset_mask={mask}"
            )
        return np.ascontiguousarray(mask)

    def _x0(self, x0: object) -> np.ndarray:
        n, k = self.num_envs, self._system.n_states
        a = np.asarray(x0)
        if a.dtype.kind not in "fiu":
            raise TypeError(
                "options['x0'] must be a state or an array of one per sub-environment, "
                f"got dtype {a.dtype}"
            )
        if a.shape == (k,):
            a = np.broadcast_to(a, (n, k))
        if a.shape != (n, k):
            raise ValueError(
                f"options['x0'] must have shape ({k},) or ({n}, {k}), got shape {a.shape}"
            )
        a = np.ascontiguousarray(a, dtype=np.float64)
        if not np.isfinite(a).all():
            raise ValueError("options['x0'] must be finite, but it contains NaN or inf")
        return a
