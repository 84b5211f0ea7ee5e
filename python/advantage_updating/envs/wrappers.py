"""Gymnasium wrappers: :class:`TimeStep` re-times an environment that integrates with a
fixed step, so that any agent can be run at any dt.

``LQR-v0`` takes ``dt`` itself; gymnasium's classic-control environments (Pendulum-v1,
Acrobot-v1, CartPole-v1 with ``attr="tau"``) integrate their dynamics with a fixed step
stored on the environment. :class:`TimeStep` changes that step and rescales what depends on
it, so that the re-timed environment describes the same physical task:

- each step integrates ``dt`` seconds (the environment's own integrator, with the new step);
- the reward is multiplied by ``dt / native_dt``: the reward per second of physical time is
  the original's, and each step's reward is the reward integrated over the step (give
  :class:`~advantage_updating.sb3.DAU` ``reward="integral"``, its default);
- an episode lasts the same physical time: a ``TimeLimit`` inside the wrapper (the one
  ``gymnasium.make`` adds) is set to ``ceil(max_episode_steps * native_dt / dt)`` steps.

At ``dt = native_dt`` the wrapper changes nothing: it agrees with the original environment
step for step.
"""

from __future__ import annotations

import math
import numbers
from typing import Any, SupportsFloat

import gymnasium
from gymnasium.wrappers import TimeLimit

__all__ = ["TimeStep"]

# The most steps a re-timed episode may take (a TimeLimit's count, an int64 elsewhere).
_MAX_STEPS = 2.0**63


class TimeStep(gymnasium.Wrapper[Any, Any, Any, Any], gymnasium.utils.RecordConstructorArgs):
    """Run ``env`` with a time step of ``dt`` seconds (see the module docstring).

    Args:
        env: an environment whose ``env.unwrapped`` integrates with the step stored in the
            attribute ``attr`` (Pendulum-v1's ``dt`` = 0.05 s, Acrobot-v1's ``dt``,
            CartPole-v1's ``tau``).
        dt: the new time step in seconds, > 0.
        attr: the name of that attribute (default ``"dt"``).

    Attributes ``dt``, ``native_dt`` and ``episode_time`` (the physical length of an
    episode, or ``None`` without a time limit) are readable through the wrapper;
    stable-baselines3 algorithms (``get_attr("dt")``) and :class:`~advantage_updating.sb3.
    DAU` find ``dt`` there.

    Example::

        env = TimeStep(gymnasium.make("Pendulum-v1"), dt=0.01)  # 1000 steps of 0.01 s
    """

    def __init__(self, env: gymnasium.Env[Any, Any], dt: float, attr: str = "dt") -> None:
        # Recorded so that env.spec can recreate the wrapper (gymnasium.make(env.spec)).
        gymnasium.utils.RecordConstructorArgs.__init__(self, dt=dt, attr=attr)
        gymnasium.Wrapper.__init__(self, env)
        if isinstance(dt, bool) or not isinstance(dt, numbers.Real):
            raise TypeError(f"dt must be a real number, got {type(dt).__name__}")
        dt = float(dt)
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be finite and > 0, got {dt!r}")
        if not isinstance(attr, str):
            raise TypeError(f"attr must be a str (an attribute name), got {type(attr).__name__}")
        base = env.unwrapped
        native = getattr(base, attr, None)
        if (
            isinstance(native, bool)
            or not isinstance(native, numbers.Real)
            or not (0 < native < math.inf)
        ):
            raise ValueError(
                f"{type(base).__name__} has no positive time step attribute {attr!r}: "
                "TimeStep needs an environment that integrates with a fixed step (pass attr= "
                "to name it)"
            )
        limit = _find_time_limit(env)
        if limit is not None:
            # The re-timed episode's step count must be a count: a dt so small that the
            # same physical time takes more than 2**63 steps would never end.
            time = limit._max_episode_steps * float(native)
            if not time / dt < _MAX_STEPS:
                raise ValueError(
                    f"dt must be >= {time / _MAX_STEPS:.6g} for this environment: an episode "
                    f"of {time:g} s would take more than 2**63 steps at dt = {dt!r}"
                )
        self._attr = attr
        self._native_dt = float(native)
        self._dt = dt
        self._reward_scale = dt / self._native_dt
        setattr(base, attr, dt)
        self._episode_time: float | None = None
        if limit is not None:
            native_steps = limit._max_episode_steps
            self._episode_time = native_steps * self._native_dt
            # The nearest whole number of steps to the same physical time, counted so that
            # rounding in native_steps * native_dt / dt cannot add a step.
            steps = math.ceil(native_steps * self._native_dt / dt - 1e-9)
            limit._max_episode_steps = max(1, steps)

    @property
    def dt(self) -> float:
        """Seconds per step."""
        return self._dt

    @property
    def native_dt(self) -> float:
        """The environment's own step, before wrapping."""
        return self._native_dt

    @property
    def episode_time(self) -> float | None:
        """Seconds per episode (its time limit), or None if it has none."""
        return self._episode_time

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self._reward_scale != 1.0:
            reward = float(reward) * self._reward_scale
        return obs, reward, terminated, truncated, info


def _find_time_limit(env: gymnasium.Env[Any, Any]) -> TimeLimit | None:
    while isinstance(env, gymnasium.Wrapper):
        if isinstance(env, TimeLimit):
            return env
        env = env.env
    return None
