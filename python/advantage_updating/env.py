"""The paper's benchmark as a gymnasium environment.

The state machine (exact step, exact reward, time limit, randomness) is
:class:`advantage_updating._core.LQREnvCore`; this module is its gymnasium face: spaces,
seeding, input checks and rendering.
"""

from __future__ import annotations

import dataclasses
import numbers
from typing import Any, ClassVar, SupportsFloat

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec
from gymnasium.error import ResetNeeded

from advantage_updating._core import LQREnvCore, LQRSolution, LQRVectorEnvCore

__all__ = ["LQREnv"]

ENV_ID = "advantage_updating/LQR-v0"
_RENDER_SIZE = (64, 256)  # (height, width) of an rgb_array frame
_SEED_LIMIT = 2**64
_MAX_RENDER_FPS = 10**6


def _real(name: str, value: object) -> float:
    """``value`` as a float, or TypeError (ValueError beyond float64) naming the argument."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    try:
        return float(value)
    except OverflowError:
        raise ValueError(f"{name} is too large for a float64, got {value}") from None


def _not_masked(name: str, value: object) -> None:
    """Refuses a masked array, whose mask numpy's conversions would silently drop."""
    if isinstance(value, np.ma.MaskedArray):
        raise TypeError(
            f"{name} must not be a masked array (its mask would be lost): pass "
            f"{name}.filled(value) or {name}.compressed()"
        )


def _seed64(seed: object) -> int:
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise TypeError(f"seed must be an int or None, got {type(seed).__name__}")
    seed = int(seed)
    if not 0 <= seed < _SEED_LIMIT:
        raise ValueError(f"seed must be in [0, 2**64), got {seed}")
    return seed


def _render_fps(dt: float) -> int:
    """Frames per second that play an episode in real time (one frame per step), kept an
    int in [1, 10**6]: a tiny dt's 1 / dt would not be a frame rate (or even finite)."""
    fps = 1.0 / dt
    return _MAX_RENDER_FPS if fps >= _MAX_RENDER_FPS else max(1, round(fps))


def _float32_bound(bound: float) -> np.float32:
    """The smallest float32 >= ``bound``, so that the float32 box contains every state."""
    b = np.float32(bound)
    if float(b) < bound:
        b = np.nextafter(b, np.float32(np.inf))
    return b


class _Problem:
    """What the paper calls the problem, read from the Rust core ``self._core``: shared by
    :class:`LQREnv` and :class:`~advantage_updating.LQRVectorEnv`."""

    _core: LQREnvCore | LQRVectorEnvCore

    @property
    def dt(self) -> float:
        return self._core.dt

    @property
    def gamma(self) -> float:
        return self._core.gamma

    @property
    def reward_noise_std(self) -> float:
        return self._core.reward_noise_std

    @property
    def step_discount(self) -> float:
        """gamma**dt: the discount per step, the ``gamma`` to give a discrete-time agent."""
        return self._core.step_discount

    @property
    def max_episode_steps(self) -> int | None:
        """Steps per episode, ``ceil(episode_time / dt)``, or ``None`` without a limit."""
        return self._core.max_episode_steps

    @property
    def x_bound(self) -> float:
        return self._core.x_bound

    @property
    def solution(self) -> LQRSolution:
        """The exact optimal solution (k1, k2, k3) for this env's dt and gamma."""
        return LQRSolution(self._core.dt, self._core.gamma)


class LQREnv(_Problem, gymnasium.Env[np.ndarray, np.ndarray]):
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

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 30}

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
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        try:
            low, high = init_range
        except (TypeError, ValueError):
            raise TypeError(f"init_range must be a pair (low, high), got {init_range!r}") from None
        self._core = LQREnvCore(
            _real("dt", dt),
            _real("gamma", gamma),
            _real("reward_noise_std", reward_noise_std),
            _real("init_range[0]", low),
            _real("init_range[1]", high),
            None if episode_time is None else _real("episode_time", episode_time),
            None if x_bound is None else _real("x_bound", x_bound),
            0,
        )
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": _render_fps(self._core.dt)}
        bound = _float32_bound(self._core.x_bound)
        self.observation_space = spaces.Box(-bound, bound, shape=(1,), dtype=np.float32)
        self._obs_bound = float(bound)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._seeded = False
        self._needs_reset = True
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

    @property
    def spec(self) -> EnvSpec:  # type: ignore[override]
        """How to make this env again, with its step limit in ``max_episode_steps``.

        The time limit is physical (``episode_time`` seconds), so the registration cannot
        give its number of steps; once ``dt`` is known, the env fills it in here, where
        gymnasium's wrappers that need it (``TimeAwareObservation``) look. ``gymnasium.make``
        sets the spec it made the env from; a directly constructed env has the registered
        env's spec with its own arguments.
        """
        spec = self._spec
        if spec is None:
            spec = EnvSpec(
                id=ENV_ID,
                entry_point="advantage_updating.env:LQREnv",
                vector_entry_point="advantage_updating.vector:LQRVectorEnv",
                kwargs=dict(self._kwargs),
            )
        if spec.max_episode_steps is None and self._core.max_episode_steps is not None:
            spec = dataclasses.replace(spec, max_episode_steps=self._core.max_episode_steps)
        return spec

    @spec.setter
    def spec(self, spec: EnvSpec | None) -> None:
        self._spec = spec

    # -- gymnasium API -------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None:
            seed = _seed64(seed)
        super().reset(seed=seed)
        if seed is not None:
            self._core.seed(seed)
        elif not self._seeded:
            # Unseeded first reset: gymnasium has seeded np_random from entropy; take the
            # Rust stream's seed from it.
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
                x0 = _real("options['x0']", options["x0"])
        x = self._core.reset(x0)
        self._needs_reset = False
        return self._observation(x), {"x": x}

    def step(
        self, action: np.ndarray | SupportsFloat
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise ResetNeeded("call reset() before step(), and again after an episode ends")
        x, reward, terminated, truncated = self._core.step(_action_value(action))
        if terminated or truncated:
            self._needs_reset = True
        return self._observation(x), reward, terminated, truncated, {"x": x}

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        return _frame(self._core.x, self._core.x_bound)

    def _observation(self, x: float) -> np.ndarray:
        # Clipping the float64 state to the float32 bound (a float32 number) before the
        # conversion gives the same float32 as converting and then clipping, at a fraction
        # of np.clip's cost on a one-element array.
        b = self._obs_bound
        return np.array([min(max(x, -b), b)], dtype=np.float32)


def _frame(x: float, x_bound: float) -> np.ndarray:
    """A small rgb picture of state ``x`` on the track [-x_bound, x_bound]."""
    h, w = _RENDER_SIZE
    frame = np.full((h, w, 3), 255, dtype=np.uint8)
    frame[h // 2 - 1 : h // 2 + 1, :] = 160  # the track

    def column(x: float) -> int:
        return round((min(max(x / x_bound, -1.0), 1.0) + 1.0) / 2.0 * (w - 1))

    frame[h // 4 : 3 * h // 4, column(0.0)] = (0, 150, 0)  # the goal, x = 0
    c = column(x)
    frame[h // 2 - 6 : h // 2 + 6, max(0, c - 3) : c + 4] = (200, 30, 30)  # the state
    return frame


def _action_value(action: object) -> float:
    """The scalar in ``action`` (shape (1,) or a number), with clear errors otherwise."""
    _not_masked("action", action)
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
