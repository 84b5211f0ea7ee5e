"""Deep advantage updating in physical time: the exploration noise, the learning-rate
schedules per second, and the number of updates per step."""

from __future__ import annotations

import math
import numbers

import numpy as np
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.type_aliases import Schedule

__all__ = ["ACTOR_RATE_RATIO", "OrnsteinUhlenbeckNoise", "update_schedule"]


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
    distribution. ``size`` is the number of independent coordinates or the shape of the
    action (a Box of shape (2, 2) draws (2, 2) arrays). Draws come from NumPy's global
    generator, as SB3's noises do, so that the algorithm's ``seed`` fixes them.
    """

    def __init__(self, size: int | tuple[int, ...], dt: float, std: float, time: float) -> None:
        super().__init__()
        self.size: int | tuple[int, ...] = (
            int(size) if isinstance(size, numbers.Integral) else tuple(int(k) for k in size)
        )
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


#: The actor's default learning rate relative to the critic's: 0.02 / 0.1, the ``--policy_lr``
#: and ``--lr`` of the authors' README commands (their code parses ``--policy_lr`` in
#: ``code/parse.py`` and never reads it: ``code/config.py`` gives the actor ``--lr``).
ACTOR_RATE_RATIO = 0.2


def update_schedule(dt: float, updates_per_second: float) -> tuple[int, int]:
    """(train_freq, gradient_steps) closest to ``updates_per_second`` gradient steps per
    second at time step ``dt``: several updates per step when dt is large, one update
    every few steps when it is small."""
    per_step = _positive("updates_per_second", updates_per_second) * _positive("dt", dt)
    if per_step >= 1.0:
        return 1, round(per_step)
    return max(1, round(1.0 / per_step)), 1
