"""The single environments: the paper's one-dimensional benchmark (:class:`LQREnv`) and any
linear quadratic system (:class:`LinearQuadraticEnv`), as gymnasium environments.

The state machines (exact step, exact reward, time limit, randomness) are
:class:`advantage_updating._core.LQREnvCore` and
:class:`~advantage_updating._core.LinearQuadraticEnvCore`; this module is their gymnasium
face: spaces, seeding, input checks and rendering, shared by both in :class:`_SingleEnv`.
"""

from __future__ import annotations

import dataclasses
import numbers
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec
from gymnasium.error import ResetNeeded

from advantage_updating._core import LinearQuadratic, LinearQuadraticEnvCore, LQREnvCore
from advantage_updating.envs import _checks as checks
from advantage_updating.envs._problem import _PaperProblem, _SystemProblem
from advantage_updating.envs._render import frame
from advantage_updating.envs.systems import make_system

__all__ = ["ENV_ID", "LQREnv", "LinearQuadraticEnv"]

ENV_ID = "advantage_updating/LQR-v0"
ENTRY_POINT = "advantage_updating.envs:LQREnv"
VECTOR_ENTRY_POINT = "advantage_updating.envs:LQRVectorEnv"
LQ_ENV_ID = "advantage_updating/LinearQuadratic-v0"
LQ_ENTRY_POINT = "advantage_updating.envs:LinearQuadraticEnv"
LQ_VECTOR_ENTRY_POINT = "advantage_updating.envs:LinearQuadraticVectorEnv"


class _SingleEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """What a single environment of either system does around its Rust core ``_core``:
    seeding, resets, steps, rendering. A subclass converts the state of
    ``options["x0"]`` (:meth:`_start`), the action (:meth:`_action`) and the observation
    (:meth:`_observation`)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 30}
    _core: LQREnvCore | LinearQuadraticEnvCore
    # The registered id, entry point and vector entry point: a directly made env's spec.
    _registration: ClassVar[tuple[str, str, str]]

    def _spaces(self, n_states: int, n_actions: int, render_fps: int) -> None:
        """The frame rate, the spaces and the reset state, once ``_core`` is built."""
        self.metadata = {**self.metadata, "render_fps": render_fps}
        bound = checks.float32_bound(self._core.x_bound)
        self.observation_space = spaces.Box(-bound, bound, shape=(n_states,), dtype=np.float32)
        self._obs_bound = float(bound)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(n_actions,), dtype=np.float32)
        self._seeded = False
        self._needs_reset = True

    # -- gymnasium API -------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None:
            seed = checks.seed64(seed)
        super().reset(seed=seed)
        if seed is not None:
            self._core.seed(seed)
        elif not self._seeded:
            # Unseeded first reset: gymnasium has seeded np_random from entropy; take the
            # Rust stream's seed from it.
            self._core.seed(int(self.np_random.integers(0, 2**63)))
        self._seeded = True
        x0 = checks.x0_option(options)
        if x0 is not None:
            x0 = self._start(x0)
        x = self._core.reset(x0)  # type: ignore[arg-type]
        self._needs_reset = False
        return self._observation(x), {"x": x}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise ResetNeeded("call reset() before step(), and again after an episode ends")
        x, reward, terminated, truncated = self._core.step(self._action(action))  # type: ignore[arg-type]
        if terminated or truncated:
            self._needs_reset = True
        return self._observation(x), reward, terminated, truncated, {"x": x}

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        return frame(self._core.x, self._core.x_bound)

    @property
    def spec(self) -> EnvSpec:  # type: ignore[override]
        """How to make this env again, with its step limit in ``max_episode_steps``.

        The time limit is physical (``episode_time`` seconds), so the registration cannot
        give its number of steps; once ``dt`` is known, the env fills it in here, where
        gymnasium's wrappers that need it (``TimeAwareObservation``) look. ``gymnasium.make``
        sets the spec it made the env from; a directly constructed env has the registered
        env's spec with its own arguments.
        """
        # getattr: an env pickled before it kept a spec has none of its own.
        spec = getattr(self, "_spec", None)
        if spec is None:
            env_id, entry_point, vector_entry_point = self._registration
            spec = EnvSpec(
                id=env_id,
                entry_point=entry_point,
                vector_entry_point=vector_entry_point,
                kwargs=dict(getattr(self, "_kwargs", {})),
            )
        if spec.max_episode_steps is None and self._core.max_episode_steps is not None:
            spec = dataclasses.replace(spec, max_episode_steps=self._core.max_episode_steps)
        return spec

    @spec.setter
    def spec(self, spec: EnvSpec | None) -> None:
        self._spec = spec

    # -- what a subclass converts --------------------------------------------------------

    def _start(self, x0: object) -> Any:
        raise NotImplementedError

    def _action(self, action: object) -> Any:
        raise NotImplementedError

    def _observation(self, x: Any) -> np.ndarray:
        raise NotImplementedError


class LQREnv(_PaperProblem, _SingleEnv):
    """Baird's one-dimensional linear quadratic regulator, sampled every ``dt`` seconds.

    The state ``x`` moves as dx/dt = u, with the action ``u`` held for ``dt`` seconds, so
    one step is exactly x' = x + dt u; the reward is the exact discounted integral
    R_dt(x, u) = -Int_0^dt gamma^tau [(x + tau u)^2 + u^2] dtau (the paper's eq. 18), plus
    Gaussian noise of std ``reward_noise_std`` (Figure 1's noisy reinforcement). The return
    Sum_i (gamma^dt)^i R_i (eq. 19) is what the optimal value V*(x) = -k2 x^2 measures, so
    an agent should discount with :attr:`step_discount` = gamma**dt per step, not ``gamma``.

    Args:
        dt: seconds between decisions, > 0.
        gamma: discount per second, in (0, 1]; 0.9 is the paper's.
        reward_noise_std: std of the Gaussian noise added to each reward.
        init_range: ``reset`` draws x uniformly from this interval.
        episode_time: each episode is truncated after this many seconds of physical time,
            i.e. after ``ceil(episode_time / dt)`` steps, so episodes mean the same at
            every dt. ``None`` never truncates.
        x_bound: the observation space is the float32 box [-x_bound, x_bound]. By default
            it is the largest |x| reachable within an episode (|u| <= 1, so
            max|init_range| + episode_time, up to rounding): a time-limited episode can then
            never leave it. Without a time limit the default is 100. If the state does
            leave it (with a smaller ``x_bound``, or no time limit), the step returns
            ``terminated=True``, the observation clipped to the box and the true state in
            ``info["x"]``.
        render_mode: ``None`` or ``"rgb_array"`` (a small picture of the state).

    Actions are float32 arrays of shape (1,) (a plain number is accepted too); values
    outside [-1, 1] are clipped, as in the paper. All randomness (initial states, reward
    noise) comes from one Xoshiro256++ stream in Rust, seeded by ``reset(seed=...)``.
    ``reset(options={"x0": x})`` starts from a given state.
    """

    _core: LQREnvCore
    _registration = (ENV_ID, ENTRY_POINT, VECTOR_ENTRY_POINT)

    def __init__(
        self,
        dt: float = 0.03,
        gamma: float = 0.9,
        reward_noise_std: float = 0.0,
        init_range: tuple[float, float] = (-1.0, 1.0),
        episode_time: float | None = 10.0,
        x_bound: float | None = None,
        render_mode: str | None = None,
    ) -> None:
        checks.render_mode(self.metadata, render_mode)
        low, high = checks.pair(init_range)
        self._core = LQREnvCore(
            checks.real("dt", dt),
            checks.real("gamma", gamma),
            checks.real("reward_noise_std", reward_noise_std),
            checks.real("init_range[0]", low),
            checks.real("init_range[1]", high),
            None if episode_time is None else checks.real("episode_time", episode_time),
            None if x_bound is None else checks.real("x_bound", x_bound),
            0,
        )
        self.render_mode = render_mode
        self._spaces(1, 1, checks.render_fps(self._core.dt))
        self._spec: EnvSpec | None = None
        self._kwargs: dict[str, Any] = {
            "dt": self._core.dt,
            "gamma": self._core.gamma,
            "reward_noise_std": self._core.reward_noise_std,
            "init_range": self._core.init_range,
            "episode_time": self._core.episode_time,
            "x_bound": None if x_bound is None else self._core.x_bound,
            "render_mode": render_mode,
        }

    # -- what the paper calls the problem ------------------------------------------------

    @property
    def state(self) -> float:
        """The current state x in float64 (observations are float32)."""
        return self._core.x

    def _start(self, x0: object) -> float:
        return checks.real("options['x0']", x0)

    def _action(self, action: object) -> float:
        return _action_value(action)

    def _observation(self, x: float) -> np.ndarray:
        # Clipping the float64 state to the float32 bound (a float32 number) before the
        # conversion gives the same float32 as converting and then clipping, at a fraction
        # of np.clip's cost on a one-element array.
        b = self._obs_bound
        return np.array([min(max(x, -b), b)], dtype=np.float32)


class LinearQuadraticEnv(_SystemProblem, _SingleEnv):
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

    _core: LinearQuadraticEnvCore
    _registration = (LQ_ENV_ID, LQ_ENTRY_POINT, LQ_VECTOR_ENTRY_POINT)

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
        checks.render_mode(self.metadata, render_mode)
        self._system = make_system(system, dt, gamma, n_states, n_actions, system_seed)
        low, high = checks.init_range(init_range)
        self._core = LinearQuadraticEnvCore(
            self._system,
            checks.real("reward_noise_std", reward_noise_std),
            low,
            high,
            None if episode_time is None else checks.real("episode_time", episode_time),
            None if x_bound is None else checks.real("x_bound", x_bound),
            0,
        )
        n, m = self._system.n_states, self._system.n_actions
        self.render_mode = render_mode
        self._spaces(n, m, max(1, round(1.0 / self._system.dt)))
        self._spec: EnvSpec | None = None
        self._kwargs: dict[str, Any] = {
            "system": system,
            "dt": dt,
            "gamma": gamma,
            "n_states": n_states,
            "n_actions": n_actions,
            "system_seed": system_seed,
            "reward_noise_std": self._core.reward_noise_std,
            "init_range": (low, high),
            "episode_time": episode_time,
            "x_bound": None if x_bound is None else self._core.x_bound,
            "render_mode": render_mode,
        }

    @property
    def state(self) -> np.ndarray:
        """The current state x in float64 (observations are float32)."""
        return self._core.x

    def _start(self, x0: object) -> list[float]:
        return checks.state_row(x0, self._system.n_states).tolist()

    def _action(self, action: object) -> np.ndarray:
        return _action_row(action, self._system.n_actions)

    def _observation(self, x: np.ndarray) -> np.ndarray:
        b = self._obs_bound
        return np.clip(x, -b, b).astype(np.float32)


def _action_value(action: object) -> float:
    """The scalar in ``action`` (shape (1,) or a number), with clear errors otherwise."""
    checks.not_masked("action", action)
    if isinstance(action, np.ndarray):
        if action.shape not in ((1,), ()):
            raise ValueError(f"action must have shape (1,), got shape {action.shape}")
        if action.dtype.kind not in "fiu":
            raise TypeError(f"action must be a real number array, got dtype {action.dtype}")
        return float(action.item())
    if isinstance(action, bool) or not isinstance(action, numbers.Real):
        a = np.asarray(action)
        if a.dtype.kind in "fiu":
            return _action_value(a)
        raise TypeError(f"action must be an array of shape (1,), got {type(action).__name__}")
    return float(action)


def _action_row(action: object, m: int) -> np.ndarray:
    a = action if isinstance(action, np.ndarray) else np.asarray(action)
    if a.dtype.kind not in "fiu":
        raise TypeError(f"action must be a real number array, got dtype {a.dtype}")
    if a.shape != (m,) and not (m == 1 and a.shape == ()):
        raise ValueError(f"action must have shape ({m},), got shape {a.shape}")
    return np.ascontiguousarray(a.reshape(m), dtype=np.float64)
