"""The paper's benchmark as a gymnasium vector environment, stepped in one Rust call.

:class:`LQRVectorEnv` is ``num_envs`` copies of :class:`~advantage_updating.LQREnv`
behind one :class:`advantage_updating._core.LQRVectorEnvCore`: the same exact step and
reward (the paper's eq. 18), the same per-environment random streams, and gymnasium's
autoreset rules applied exactly as :class:`gymnasium.vector.SyncVectorEnv` applies them,
at a fraction of the cost.
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from advantage_updating._core import LQRVectorEnvCore
from advantage_updating.env import (
    _SEED_LIMIT,
    _frame,
    _not_masked,
    _Problem,
    _real,
    _render_fps,
    _seed64,
)

__all__ = ["LQRVectorEnv"]

# The core's limit on sub-environments (49 bytes each: far beyond any memory) and a bound on
# threads that keeps the argument a machine integer.
_MAX_ENVS = 2**32 - 1
_MAX_THREADS = 2**16


def _autoreset_mode(mode: object) -> AutoresetMode:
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


class LQRVectorEnv(_Problem, VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """``num_envs`` independent copies of :class:`~advantage_updating.LQREnv`, stepped at once.

    Each sub-environment is Baird's one-dimensional LQR sampled every ``dt`` seconds:
    x' = x + dt u with u held for ``dt`` seconds and clipped to [-1, 1], and the exact
    discounted reward R_dt(x, u) of eq. 18 plus Gaussian noise of std ``reward_noise_std``.
    Discount with :attr:`step_discount` = gamma**dt per step (eq. 19).

    The arguments are :class:`~advantage_updating.LQREnv`'s, plus:

    Args:
        num_envs: number of sub-environments, >= 1.
        max_episode_steps: if given, episodes are also truncated after this many steps, as
            ``gymnasium.make(..., max_episode_steps=n)`` does with a ``TimeLimit``.
        autoreset_mode: a :class:`gymnasium.vector.AutoresetMode` (or its value):
            ``NEXT_STEP`` (the default), ``SAME_STEP`` or ``DISABLED``, with exactly
            :class:`~gymnasium.vector.SyncVectorEnv`'s semantics, stored in
            ``metadata["autoreset_mode"]``.
        num_threads: threads a step is split across, once each thread gets at least 32,768
            sub-environments (smaller batches always step on the calling thread, since
            starting threads costs ~50 us a step). The default, 1, suits the usual case of
            an agent training in the same process on a small machine: a second thread only
            pays for very large batches on an otherwise idle core (1.7x at 262,144
            sub-environments on an idle 2-core machine). The numbers are the
            same for every value.

    Observations are float32 arrays of shape (num_envs, 1) (clipped to the observation
    box; the true states are in ``info["x"]``), rewards float64 and flags bool arrays of
    shape (num_envs,); every call returns new arrays. Actions have shape (num_envs, 1) or
    (num_envs,). ``reset(seed=s)`` seeds sub-environment i with s + i, so that it
    reproduces ``LQREnv`` reset with that seed number for number; a list of seeds (with
    ``None`` entries to continue a stream) is accepted too. ``reset`` accepts the options
    ``"x0"`` (a number, or one per sub-environment) and ``"reset_mask"`` (a bool array
    selecting the sub-environments to reset).
    """

    metadata: dict[str, Any] = {  # noqa: RUF012 (gymnasium's convention; copied per instance)
        "render_modes": ["rgb_array"],
        "render_fps": 30,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        dt: float = 0.03,
        gamma: float = 0.9,
        reward_noise_std: float = 0.0,
        init_range: tuple[float, float] = (-1.0, 1.0),
        episode_time: float | None = 10.0,
        x_bound: float | None = None,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        num_threads: int = 1,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, numbers.Integral):
            raise TypeError(f"num_envs must be an int, got {type(num_envs).__name__}")
        if not 1 <= num_envs <= _MAX_ENVS:
            raise ValueError(f"num_envs must be an integer in [1, 2**32 - 1], got {num_envs}")
        if max_episode_steps is not None:
            if isinstance(max_episode_steps, bool) or not isinstance(
                max_episode_steps, numbers.Integral
            ):
                raise TypeError(
                    "max_episode_steps must be an int or None, "
                    f"got {type(max_episode_steps).__name__}"
                )
            if not 1 <= max_episode_steps < 2**64:
                raise ValueError(
                    "max_episode_steps must be an integer in [1, 2**64 - 1] or None, "
                    f"got {max_episode_steps}"
                )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        mode = _autoreset_mode(autoreset_mode)
        if isinstance(num_threads, bool) or not isinstance(num_threads, numbers.Integral):
            raise TypeError(f"num_threads must be an int, got {type(num_threads).__name__}")
        if not 1 <= num_threads <= _MAX_THREADS:
            raise ValueError(
                f"num_threads must be an integer in [1, {_MAX_THREADS}], got {num_threads}"
            )
        try:
            low, high = init_range
        except (TypeError, ValueError):
            raise TypeError(f"init_range must be a pair (low, high), got {init_range!r}") from None
        self._core = LQRVectorEnvCore(
            int(num_envs),
            _real("dt", dt),
            _real("gamma", gamma),
            _real("reward_noise_std", reward_noise_std),
            _real("init_range[0]", low),
            _real("init_range[1]", high),
            None if episode_time is None else _real("episode_time", episode_time),
            None if x_bound is None else _real("x_bound", x_bound),
            None if max_episode_steps is None else int(max_episode_steps),
            mode.value,
            0,
        )
        self._core.num_threads = int(num_threads)
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.autoreset_mode = mode
        self.metadata = {
            **self.metadata,
            "render_fps": _render_fps(self._core.dt),
            "autoreset_mode": mode,
        }
        bound = np.float32(self._core.obs_bound)
        self.single_observation_space = spaces.Box(-bound, bound, shape=(1,), dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._seeded = np.zeros(self.num_envs, dtype=np.bool_)

    # -- what the paper calls the problem ------------------------------------------------

    @property
    def state(self) -> np.ndarray:
        """The current states of all sub-environments in float64 (a new array)."""
        return self._core.x

    # -- gymnasium API -------------------------------------------------------------------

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
        # An unseeded first reset draws each stream's seed from entropy, as LQREnv does.
        fresh = selected & ~self._seeded & np.array([s is None for s in seeds])
        seed_values = np.array([0 if s is None else s for s in seeds], dtype=np.uint64)
        if fresh.any():
            seed_values[fresh] = self.np_random.integers(
                0, 2**63, size=int(fresh.sum()), dtype=np.uint64
            )
        given = selected & (np.array([s is not None for s in seeds]) | fresh)
        if x0 is not None:
            # Checked here so that a refused reset leaves the streams unchanged.
            bad = selected & (np.abs(x0) > self._core.x_bound)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                b = self._core.x_bound
                raise ValueError(
                    f"options['x0'] must be in [-x_bound, x_bound] = [-{b}, {b}], "
                    f"got {x0[i]} for sub-environment {i}"
                )
        self._core.seed(seed_values, given)
        obs, x = self._core.reset(mask, x0)
        self._seeded |= selected
        if mask is None:
            return obs, {"x": x, "_x": np.ones(n, dtype=np.bool_)}
        return obs, {"x": np.where(mask, x, 0.0), "_x": mask.copy()}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        obs, x, reward, terminated, truncated, x_mask, final_obs, final_x = self._core.step(
            self._actions(actions)
        )
        infos: dict[str, Any] = {"x": x, "_x": x_mask}
        if final_x is not None:
            done = terminated | truncated
            if done.any():
                # SyncVectorEnv's SAME_STEP convention: the last observation of each
                # finished episode in an object array, its info in "final_info".
                n = self.num_envs
                ended = np.flatnonzero(done)
                objs = np.full(n, None, dtype=object)
                for i in ended:
                    objs[i] = final_obs[i]
                fx = np.zeros(n)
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
        return tuple(_frame(float(x), b) for x in self._core.x)

    # -- input checks --------------------------------------------------------------------

    def _actions(self, actions: object) -> np.ndarray:
        _not_masked("actions", actions)
        a = actions if isinstance(actions, np.ndarray) else np.asarray(actions)
        if a.dtype.kind not in "fiu":
            raise TypeError(f"actions must be a real number array, got dtype {a.dtype}")
        n = self.num_envs
        if a.shape != (n, 1) and a.shape != (n,):
            raise ValueError(f"actions must have shape ({n}, 1) or ({n},), got shape {a.shape}")
        a = a.reshape(n)
        if a.dtype == np.float32 or a.dtype == np.float64:
            # The core reads float32 and float64 in place.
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
        n = self.num_envs
        _not_masked("options['x0']", x0)
        if isinstance(x0, numbers.Real) and not isinstance(x0, bool):
            a = np.full(n, float(x0))
        else:
            a = np.asarray(x0)
            if a.dtype.kind not in "fiu":
                raise TypeError(
                    "options['x0'] must be a real number or an array of one per "
                    f"sub-environment, got dtype {a.dtype}"
                )
            if a.shape != (n,):
                raise ValueError(
                    f"options['x0'] must be a number or have shape ({n},), got shape {a.shape}"
                )
            a = np.ascontiguousarray(a, dtype=np.float64)
        if not np.isfinite(a).all():
            raise ValueError("options['x0'] must be finite, but it contains NaN or inf")
        return a
