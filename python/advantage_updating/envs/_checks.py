"""The environments' argument checks: each turns a user's value into what the Rust core
takes, or raises an error that names the argument."""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

SEED_LIMIT = 2**64
_MAX_RENDER_FPS = 10**6
# The core's limit on sub-environments (49 bytes each: far beyond any memory) and a bound on
# threads that keeps the argument a machine integer.
MAX_ENVS = 2**32 - 1
MAX_THREADS = 2**16


def real(name: str, value: object) -> float:
    """``value`` as a float, or TypeError (ValueError beyond float64) naming the argument."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    try:
        return float(value)
    except OverflowError:
        raise ValueError(f"{name} is too large for a float64, got {value}") from None


def int_or_none(name: str, value: object) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an int or None, got {type(value).__name__}")
    return int(value)


def not_masked(name: str, value: object) -> None:
    """Refuses a masked array, whose mask numpy's conversions would silently drop."""
    if isinstance(value, np.ma.MaskedArray):
        raise TypeError(
            f"{name} must not be a masked array (its mask would be lost): pass "
            f"{name}.filled(value) or {name}.compressed()"
        )


def seed64(seed: object) -> int:
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise TypeError(f"seed must be an int or None, got {type(seed).__name__}")
    seed = int(seed)
    if not 0 <= seed < SEED_LIMIT:
        raise ValueError(f"seed must be in [0, 2**64), got {seed}")
    return seed


def pair(value: object) -> tuple[Any, Any]:
    """``init_range`` as a pair (low, high), not yet checked."""
    try:
        low, high = value  # type: ignore[misc]
    except (TypeError, ValueError):
        raise TypeError(f"init_range must be a pair (low, high), got {value!r}") from None
    return low, high


def init_range(value: object) -> tuple[float, float]:
    """``init_range`` as the pair (low, high) of floats."""
    low, high = pair(value)
    return real("init_range[0]", low), real("init_range[1]", high)


def x0_option(options: dict[str, Any] | None) -> object:
    """A single environment's ``reset`` options: its ``"x0"`` (None without one); any other
    option is refused."""
    if not options:
        return None
    unknown = set(options) - {"x0"}
    if unknown:
        raise ValueError(f"unknown reset options {sorted(unknown)}; the accepted option is 'x0'")
    return options.get("x0")


def state_row(x0: object, n: int) -> np.ndarray:
    """A single environment's ``options["x0"]`` for an n-dimensional state: a finite
    float64 array of shape (n,)."""
    a = np.asarray(x0)
    if a.dtype.kind not in "fiu":
        raise TypeError(f"options['x0'] must be a real array of shape ({n},), got {a.dtype}")
    if a.shape != (n,):
        raise ValueError(f"options['x0'] must have shape ({n},), got shape {a.shape}")
    a = a.astype(np.float64)
    if not np.isfinite(a).all():
        raise ValueError("options['x0'] must be finite, but it contains NaN or inf")
    return a


def render_mode(metadata: dict[str, Any], mode: object) -> None:
    """Refuses a render mode not in ``metadata["render_modes"]`` (None is always accepted)."""
    if mode is not None and mode not in metadata["render_modes"]:
        raise ValueError(
            f"render_mode must be None or one of {metadata['render_modes']}, got {mode!r}"
        )


def num_envs(value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"num_envs must be an int, got {type(value).__name__}")
    if not 1 <= value <= MAX_ENVS:
        raise ValueError(f"num_envs must be an integer in [1, 2**32 - 1], got {value}")
    return int(value)


def autoreset_mode(mode: object) -> AutoresetMode:
    if isinstance(mode, AutoresetMode):
        return mode
    try:
        return AutoresetMode(mode)
    except ValueError:
        names = [m.value for m in AutoresetMode]
        raise ValueError(
            f"autoreset_mode must be a gymnasium.vector.AutoresetMode or one of {names}, "
            f"got {mode!r}"
        ) from None


def render_fps(dt: float) -> int:
    """Frames per second that play an episode in real time (one frame per step), kept an
    int in [1, 10**6]: a tiny dt's 1 / dt would not be a frame rate (or even finite)."""
    fps = 1.0 / dt
    return _MAX_RENDER_FPS if fps >= _MAX_RENDER_FPS else max(1, round(fps))


def float32_bound(bound: float) -> np.float32:
    """The smallest float32 >= ``bound``, so that the float32 box contains every state."""
    b = np.float32(bound)
    if float(b) < bound:
        b = np.nextafter(b, np.float32(np.inf))
    return b
