"""The vector environments: ``num_envs`` copies of the paper's benchmark
(:class:`LQRVectorEnv`) or of any linear quadratic system (:class:`LinearQuadraticVectorEnv`),
stepped in one Rust call.

Both are their single environment's sub-environments behind one core
(:class:`advantage_updating._core.LQRVectorEnvCore`,
:class:`~advantage_updating._core.LinearQuadraticVectorEnvCore`): the same exact step and
reward (the paper's eq. 18), the same per-environment random streams, and gymnasium's
autoreset rules applied exactly as :class:`gymnasium.vector.SyncVectorEnv` applies them,
at a fraction of the cost. What they share is :class:`_VectorEnv`.
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from advantage_updating._core import (
    LinearQuadratic,
    LinearQuadraticVectorEnvCore,
    LQRVectorEnvCore,
)
from advantage_updating.envs import _checks as checks
from advantage_updating.envs._problem import _PaperProblem, _SystemProblem
from advantage_updating.envs._render import frame
from advantage_updating.envs._sub_envs import _SubEnvironments
from advantage_updating.envs.systems import make_system

__all__ = ["LQRVectorEnv", "LinearQuadraticVectorEnv"]


class _VectorEnv(_SubEnvironments, VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """What a vector environment of either system does around its Rust core ``_core``:
    seeding (sub-environment i gets seed + i, reported in ``np_random_seed``), masked resets
    (a first reset must reset all), steps with gymnasium's autoreset conventions, rendering,
    and the sub-environments one at a time (``call``, ``get_attr``, ``set_attr``, from
    :class:`_SubEnvironments`). A subclass checks the shapes of the actions
    (:meth:`_action_rows`) and of ``options["x0"]`` (:meth:`_x0`, and :meth:`_single_x0` for
    one sub-environment's reset)."""

    metadata: dict[str, Any] = {  # noqa: RUF012 (gymnasium's convention; copied per instance)
        "render_modes": ["rgb_array"],
        "render_fps": 30,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }
    _core: LQRVectorEnvCore | LinearQuadraticVectorEnvCore

    def _spaces(
        self,
        num_envs: int,
        render_mode: str | None,
        mode: AutoresetMode,
        n_states: int,
        n_actions: int,
        render_fps: int,
    ) -> None:
        """The attributes, spaces and reset state, once ``_core`` is built."""
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "render_fps": render_fps, "autoreset_mode": mode}
        bound = np.float32(self._core.obs_bound)
        self.single_observation_space = spaces.Box(
            -bound, bound, shape=(n_states,), dtype=np.float32
        )
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(n_actions,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._seeded = np.zeros(self.num_envs, dtype=np.bool_)
        # The seed each sub-environment's stream last started from (given or drawn), where
        # known (a pickle from before the base kept them knows none).
        self._stream_seeds = np.zeros(self.num_envs, dtype=np.uint64)
        self._seed_known = np.zeros(self.num_envs, dtype=np.bool_)
        # Attributes given to sub-environments with set_attr: name -> {index: value}.
        self._sub_env_attrs: dict[str, dict[int, Any]] = {}

    def __setstate__(self, state: dict[str, Any]) -> None:
        # Pickles from before the shared base: LQRVectorEnv's knew its seeds, and
        # LinearQuadraticVectorEnv's kept neither seeds nor sub-environment attributes.
        n = len(state["_seeded"])
        if "_seed_known" not in state:
            known = "_stream_seeds" in state
            state["_seed_known"] = state["_seeded"].copy() if known else np.zeros(n, np.bool_)
        state.setdefault("_stream_seeds", np.zeros(n, dtype=np.uint64))
        state.setdefault("_sub_env_attrs", {})
        self.__dict__.update(state)

    @property
    def np_random_seed(self) -> tuple[int, ...]:  # type: ignore[override]
        """The seed each sub-environment's stream started from, as
        ``SyncVectorEnv.np_random_seed`` gives each sub-environment's: ``reset(seed=s)`` gives
        s + i, an unseeded reset keeps it, and a first unseeded reset gives the seed drawn
        from entropy (``reset(seed=...)`` with it replays the stream). -1 before the first
        reset (and for an env unpickled from a version that did not keep them, until its
        next seeded reset)."""
        seeds = self._stream_seeds.tolist()
        known = self._seed_known.tolist()
        return tuple(int(s) if k else -1 for s, k in zip(seeds, known, strict=True))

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
        self._check_first_reset(mask)
        if isinstance(seed, numbers.Integral) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
        obs, x = self._reset_selected(seeds, mask, x0)
        if mask is None:
            return obs, {"x": x, "_x": np.ones(n, dtype=np.bool_)}
        rows = mask if x.ndim == 1 else mask[:, None]
        return obs, {"x": np.where(rows, x, 0.0), "_x": mask.copy()}

    def _reset_selected(
        self, seeds: list[int | None], mask: np.ndarray | None, x0: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Resets the sub-environments in ``mask`` (all without one): every observation and
        state. Refused (ValueError), with every stream unchanged, for an x0 out of range."""
        n = self.num_envs
        selected = np.ones(n, dtype=np.bool_) if mask is None else mask
        # An unseeded first reset draws each stream's seed from entropy, as the single
        # environment does.
        fresh = selected & ~self._seeded & np.array([s is None for s in seeds])
        seed_values = np.array([0 if s is None else s for s in seeds], dtype=np.uint64)
        if fresh.any():
            seed_values[fresh] = self.np_random.integers(
                0, 2**63, size=int(fresh.sum()), dtype=np.uint64
            )
        given = selected & (np.array([s is not None for s in seeds]) | fresh)
        if x0 is not None:
            # Checked here so that a refused reset leaves the streams unchanged.
            out = np.abs(x0) > self._core.x_bound
            where = ""
            if out.ndim > 1:
                out, where = out.any(axis=1), " in every coordinate"
            bad = selected & out
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                b = self._core.x_bound
                raise ValueError(
                    f"options['x0'] must be in [-x_bound, x_bound] = [-{b}, {b}]{where}, "
                    f"got {x0[i]} for sub-environment {i}"
                )
        self._core.seed(seed_values, given)
        obs, x = self._core.reset(mask, x0)  # type: ignore[arg-type]
        self._seeded |= selected
        self._started(seed_values, given)
        return obs, x

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        obs, x, reward, terminated, truncated, x_mask, final_obs, final_x = self._step_core(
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
                fx = np.zeros(final_x.shape)
                fx[ended] = final_x[ended]
                infos["final_obs"] = objs
                infos["_final_obs"] = done
                infos["final_info"] = {"x": fx, "_x": done.copy()}
                infos["_final_info"] = done.copy()
        return obs, reward, terminated, truncated, infos

    def render(self) -> tuple[np.ndarray | None, ...]:
        """One frame per sub-environment (``None`` each without ``render_mode``)."""
        return tuple(self._frames(range(self.num_envs)))

    def _frames(self, indices: Sequence[int]) -> list[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None for _ in indices]
        x, b = self._core.x, self._core.x_bound
        return [frame(x[i] if x.ndim > 1 else float(x[i]), b) for i in indices]

    # -- what a subclass adds --------------------------------------------------------------

    def _check_first_reset(self, mask: np.ndarray | None) -> None:
        if mask is not None and not self._seeded[~mask].all():
            # Refused before anything is reset: the other rows would hold no observation
            # (gymnasium's SyncVectorEnv fails inside numpy on this).
            never = np.flatnonzero(~mask & ~self._seeded).tolist()
            raise ValueError(
                f"sub-environments {never[:10]}{', ...' if len(never) > 10 else ''} have never "
                "been reset: the first reset must reset every sub-environment "
                "(call reset() without options['reset_mask'], or select them in it)"
            )

    def _started(self, seed_values: np.ndarray, given: np.ndarray) -> None:
        """After a reset: the streams in ``given`` started from ``seed_values``."""
        self._stream_seeds[given] = seed_values[given]
        self._seed_known |= given

    # -- what a subclass adds --------------------------------------------------------------

    def _step_core(self, actions: np.ndarray) -> tuple[Any, ...]:
        """The core's step as (obs, x, reward, terminated, truncated, x_mask, final_obs,
        final_x)."""
        raise NotImplementedError

    def _action_rows(self, a: np.ndarray) -> np.ndarray:
        """The real array ``a`` in the core's shape, or ValueError."""
        raise NotImplementedError

    def _x0(self, x0: object) -> np.ndarray:
        """``options["x0"]`` of a vector reset (one state for all, or one per
        sub-environment) as the core's array, or an error naming it."""
        raise NotImplementedError

    def _single_x0(self, x0: object) -> object:
        """``options["x0"]`` of one sub-environment's reset (its single environment's), or
        an error naming it."""
        raise NotImplementedError

    # -- input checks --------------------------------------------------------------------

    def _actions(self, actions: object) -> np.ndarray:
        if isinstance(actions, np.ma.MaskedArray):
            checks.not_masked("actions", actions)
        a = actions if isinstance(actions, np.ndarray) else np.asarray(actions)
        if a.dtype.kind not in "fiu":
            raise TypeError(f"actions must be a real number array, got dtype {a.dtype}")
        a = self._action_rows(a)
        if a.dtype == np.float32 or a.dtype == np.float64:
            # The core reads float32 and float64 in place.
            return np.ascontiguousarray(a)
        return np.ascontiguousarray(a, dtype=np.float64)

    def _seeds(self, seed: object) -> list[int | None]:
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, np.ndarray) and seed.ndim != 1:
            # A 0-d integer array is an int; anything else has no length to match num_envs.
            if seed.ndim == 0 and seed.dtype.kind in "iu":
                seed = int(seed)
            else:
                raise TypeError(
                    f"seed must be an int, a list of num_envs ints or None, or None, got a "
                    f"{seed.ndim}-d array of {seed.dtype}"
                )
        if isinstance(seed, numbers.Integral) and not isinstance(seed, bool):
            s = checks.seed64(seed)
            if s + n > checks.SEED_LIMIT:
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
        return [None if s is None else checks.seed64(s) for s in seed]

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


class LQRVectorEnv(_PaperProblem, _VectorEnv):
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

    _core: LQRVectorEnvCore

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
        num_envs = checks.num_envs(num_envs)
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
        checks.render_mode(self.metadata, render_mode)
        mode = checks.autoreset_mode(autoreset_mode)
        if isinstance(num_threads, bool) or not isinstance(num_threads, numbers.Integral):
            raise TypeError(f"num_threads must be an int, got {type(num_threads).__name__}")
        if not 1 <= num_threads <= checks.MAX_THREADS:
            raise ValueError(
                f"num_threads must be an integer in [1, {checks.MAX_THREADS}], got {num_threads}"
            )
        low, high = checks.pair(init_range)
        self._core = LQRVectorEnvCore(
            num_envs,
            checks.real("dt", dt),
            checks.real("gamma", gamma),
            checks.real("reward_noise_std", reward_noise_std),
            checks.real("init_range[0]", low),
            checks.real("init_range[1]", high),
            None if episode_time is None else checks.real("episode_time", episode_time),
            None if x_bound is None else checks.real("x_bound", x_bound),
            None if max_episode_steps is None else int(max_episode_steps),
            mode.value,
            0,
        )
        self._core.num_threads = int(num_threads)
        self._spaces(num_envs, render_mode, mode, 1, 1, checks.render_fps(self._core.dt))

    # -- what the paper calls the problem ------------------------------------------------

    @property
    def state(self) -> np.ndarray:
        """The current states of all sub-environments in float64 (a new array)."""
        return self._core.x

    # -- what the paper's system adds to the base ----------------------------------------

    _sub_env_problem = ("solution",)

    def _step_core(self, actions: np.ndarray) -> tuple[Any, ...]:
        return self._core.step(actions)

    def _action_rows(self, a: np.ndarray) -> np.ndarray:
        n = self.num_envs
        if a.shape != (n, 1) and a.shape != (n,):
            raise ValueError(f"actions must have shape ({n}, 1) or ({n},), got shape {a.shape}")
        return a.reshape(n)

    def _x0(self, x0: object) -> np.ndarray:
        n = self.num_envs
        checks.not_masked("options['x0']", x0)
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

    def _single_x0(self, x0: object) -> float:
        return checks.real("options['x0']", x0)


class LinearQuadraticVectorEnv(_SystemProblem, _VectorEnv):
    """``num_envs`` independent copies of :class:`LinearQuadraticEnv`, stepped in one call.

    The arguments are :class:`LinearQuadraticEnv`'s, plus ``num_envs``, ``max_episode_steps``
    (a step limit on top of ``episode_time``'s, as ``gymnasium.make(...,
    max_episode_steps=n)`` adds a ``TimeLimit``) and ``autoreset_mode``
    (:class:`gymnasium.vector.AutoresetMode`: ``NEXT_STEP``, ``SAME_STEP`` or ``DISABLED``,
    with exactly :class:`~gymnasium.vector.SyncVectorEnv`'s semantics).

    Observations are float32 arrays (num_envs, n), rewards float64 and flags bool arrays
    (num_envs,), ``info["x"]`` the float64 states (num_envs, n); actions have shape
    (num_envs, m) (or (num_envs,) when m = 1). ``reset(seed=s)`` seeds sub-environment i
    with s + i, so that it reproduces :class:`LinearQuadraticEnv` reset with that seed (as
    :attr:`np_random_seed` reports); ``reset`` accepts the options ``"x0"`` (a state, or one
    row per sub-environment) and ``"reset_mask"`` (a first reset must reset all).
    ``call``, ``get_attr`` and ``set_attr`` act on sub-environments one at a time, as on
    :class:`LQRVectorEnv` (their ``state`` is a float64 array of shape (n,), and ``system``
    is shared by all).
    """

    _core: LinearQuadraticVectorEnvCore
    _sub_env_problem = ("system",)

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
        num_envs = checks.num_envs(num_envs)
        max_steps = checks.int_or_none("max_episode_steps", max_episode_steps)
        if max_steps is not None and max_steps < 1:
            raise ValueError(
                f"max_episode_steps must be an integer >= 1 or None, got {max_episode_steps}"
            )
        checks.render_mode(self.metadata, render_mode)
        mode = checks.autoreset_mode(autoreset_mode)
        self._system = make_system(system, dt, gamma, n_states, n_actions, system_seed)
        low, high = checks.init_range(init_range)
        self._core = LinearQuadraticVectorEnvCore(
            num_envs,
            self._system,
            checks.real("reward_noise_std", reward_noise_std),
            low,
            high,
            None if episode_time is None else checks.real("episode_time", episode_time),
            None if x_bound is None else checks.real("x_bound", x_bound),
            max_steps,
            mode.value,
            0,
        )
        n, m = self._system.n_states, self._system.n_actions
        self._spaces(num_envs, render_mode, mode, n, m, max(1, round(1.0 / self._system.dt)))

    @property
    def state(self) -> np.ndarray:
        """The current states of all sub-environments in float64, (num_envs, n)."""
        return self._core.x

    def _step_core(self, actions: np.ndarray) -> tuple[Any, ...]:
        obs, x, reward, terminated, truncated, final_obs, final_x = self._core.step(actions)
        x_mask = np.ones(self.num_envs, dtype=np.bool_)
        return obs, x, reward, terminated, truncated, x_mask, final_obs, final_x

    def _action_rows(self, a: np.ndarray) -> np.ndarray:
        n, m = self.num_envs, self._system.n_actions
        if a.shape != (n, m) and not (m == 1 and a.shape == (n,)):
            raise ValueError(f"actions must have shape ({n}, {m}), got shape {a.shape}")
        return a.reshape(n, m)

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

    def _single_x0(self, x0: object) -> np.ndarray:
        return checks.state_row(x0, self._system.n_states)
