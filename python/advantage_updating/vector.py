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


# Attributes every sub-environment shares, by the vector env's attribute that holds them.
_SHARED_ATTRS = {
    "dt": "dt",
    "gamma": "gamma",
    "reward_noise_std": "reward_noise_std",
    "step_discount": "step_discount",
    "max_episode_steps": "max_episode_steps",
    "x_bound": "x_bound",
    "solution": "solution",
    "render_mode": "render_mode",
    "observation_space": "single_observation_space",
    "action_space": "single_action_space",
    "metadata": "metadata",
}

# The LQREnv methods a sub-environment has.
_SUB_ENV_METHODS = frozenset(
    {"reset", "step", "render", "close", "get_wrapper_attr", "set_wrapper_attr", "has_wrapper_attr"}
)


class _SubEnvMethod:
    """Method ``name`` of sub-environment ``index`` of ``env``, as ``get_attr`` returns it."""

    def __init__(self, env: LQRVectorEnv, index: int, name: str) -> None:
        self.env, self.index, self.name = env, index, name

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        env, i, name = self.env, self.index, self.name
        if name == "reset":
            return env._reset_each([i], *args, **kwargs)[0]
        if name == "render":
            return env._frames([i])[0]
        if name == "close":
            return None  # nothing is held per sub-environment
        if name == "step":
            raise ValueError(
                "the sub-environments of an LQRVectorEnv step together: call its step() "
                "with one action per sub-environment"
            )
        if name == "get_wrapper_attr":
            return env._get_attr_at([i], *args, **kwargs)[0]
        if name == "has_wrapper_attr":
            try:
                env._get_attr_at([i], *args, **kwargs)
            except AttributeError:
                return False
            return True
        return _set_wrapper_attr(env, i, *args, **kwargs)

    def __repr__(self) -> str:
        return f"<method {self.name} of sub-environment {self.index} of {self.env}>"


def _set_wrapper_attr(
    env: LQRVectorEnv, i: int, name: str, value: Any, *, force: bool = True
) -> bool:
    # gymnasium's Env.set_wrapper_attr: set it, unless force is False and it is absent.
    if not force:
        try:
            env._get_attr_at([i], name)
        except AttributeError:
            return False
    env._set_attr_at([i], name, [value])
    return True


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
        # The seed each sub-environment's stream last started from (given or drawn).
        self._stream_seeds = np.zeros(self.num_envs, dtype=np.uint64)
        # Attributes given to sub-environments with set_attr: name -> {index: value}.
        self._sub_env_attrs: dict[str, dict[int, Any]] = {}

    # -- what the paper calls the problem ------------------------------------------------

    @property
    def state(self) -> np.ndarray:
        """The current states of all sub-environments in float64 (a new array)."""
        return self._core.x

    @property
    def np_random_seed(self) -> tuple[int, ...]:  # type: ignore[override]
        """The seed each sub-environment's stream started from, as
        ``SyncVectorEnv.np_random_seed`` gives each sub-environment's: ``reset(seed=s)`` gives
        s + i, an unseeded reset keeps it, and a first unseeded reset gives the seed drawn
        from entropy (``reset(seed=...)`` with it replays the stream). -1 before the first
        reset."""
        seeds = self._stream_seeds.tolist()
        return tuple(int(s) if r else -1 for s, r in zip(seeds, self._seeded.tolist(), strict=True))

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
        if mask is not None and not self._seeded[~mask].all():
            # Refused before anything is reset: the other rows would hold no observation
            # (gymnasium's SyncVectorEnv fails inside numpy on this).
            never = np.flatnonzero(~mask & ~self._seeded).tolist()
            raise ValueError(
                f"sub-environments {never[:10]}{', ...' if len(never) > 10 else ''} have never "
                "been reset: the first reset must reset every sub-environment "
                "(call reset() without options['reset_mask'], or select them in it)"
            )
        if isinstance(seed, numbers.Integral) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
        obs, x = self._reset_selected(seeds, mask, x0)
        if mask is None:
            return obs, {"x": x, "_x": np.ones(n, dtype=np.bool_)}
        return obs, {"x": np.where(mask, x, 0.0), "_x": mask.copy()}

    def _reset_selected(
        self, seeds: list[int | None], mask: np.ndarray | None, x0: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Resets the sub-environments in ``mask`` (all without one): every observation and
        state. Refused (ValueError), with every stream unchanged, for an x0 out of range."""
        n = self.num_envs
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
        self._stream_seeds[given] = seed_values[given]
        return obs, x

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
        return tuple(self._frames(range(self.num_envs)))

    # -- the sub-environments, one at a time ----------------------------------------------
    #
    # SyncVectorEnv's call / get_attr / set_attr, and through them the SB3 adapter's
    # per-index env_method / get_attr / set_attr, act on sub-environments as LQREnv objects.
    # Here sub-environment i is a column of the core: each call acts on exactly the
    # sub-environments it addresses and gives one result per sub-environment.

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Calls method ``name`` of every sub-environment (or reads attribute ``name``), as
        :meth:`gymnasium.vector.SyncVectorEnv.call`: one result per sub-environment.

        The sub-environments' methods are :class:`~advantage_updating.LQREnv`'s ``reset``
        (a reset of that sub-environment alone), ``render``, ``close`` (nothing to release),
        ``get_wrapper_attr``, ``set_wrapper_attr`` and ``has_wrapper_attr``; ``step`` is
        refused, since the sub-environments step together (use :meth:`step`). Their
        attributes are described in :meth:`get_attr`.
        """
        return tuple(self._call_at(range(self.num_envs), name, args, kwargs))

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """Attribute ``name`` of every sub-environment, as ``SyncVectorEnv.get_attr``.

        ``state`` (the float64 state) and ``np_random_seed`` (see :attr:`np_random_seed`)
        are each sub-environment's own, and so are attributes given with :meth:`set_attr`;
        ``dt``, ``gamma``, ``reward_noise_std``, ``step_discount``, ``max_episode_steps``,
        ``x_bound``, ``solution``, ``render_mode``, ``observation_space`` and
        ``action_space`` (the single sub-environment's spaces) and ``metadata`` are shared
        by all. Any other name raises AttributeError.
        """
        return tuple(self._get_attr_at(range(self.num_envs), name))

    def set_attr(self, name: str, values: Any) -> None:
        """Sets attribute ``name`` of every sub-environment, as ``SyncVectorEnv.set_attr``:
        ``values`` is one value per sub-environment (a list or tuple) or one for all.

        A new attribute is kept per sub-environment. ``render_mode`` is shared: it can only
        be set to one value for all (ValueError otherwise). The problem's attributes
        (``dt``, ``gamma``, ``reward_noise_std``, ...), ``state``, the spaces, ``metadata``
        and the methods are read-only (AttributeError), as the first two kinds are on an
        ``LQREnv``.
        """
        n = self.num_envs
        if not isinstance(values, list | tuple):
            values = [values] * n
        if len(values) != n:
            raise ValueError(
                "Values must be a list or tuple with length equal to the number of environments. "
                f"Got `{len(values)}` values for {n} environments."
            )
        self._set_attr_at(range(n), name, list(values))

    def _call_at(
        self,
        indices: Sequence[int],
        name: str,
        args: Sequence[Any],
        kwargs: dict[str, Any],
        *,
        methods_only: bool = False,
    ) -> list[Any]:
        indices = list(indices)
        if name == "reset":
            return self._reset_each(indices, *args, **kwargs)
        if name == "render" and not args and not kwargs:
            return self._frames(indices)
        values = self._get_attr_at(indices, name)
        if not all(callable(v) for v in values):
            if methods_only:
                raise TypeError(
                    f"{name!r} is an attribute of the sub-environments, not a method: "
                    "read it with get_attr"
                )
            return values
        return [v(*args, **kwargs) for v in values]

    def _get_attr_at(self, indices: Sequence[int], name: str) -> list[Any]:
        indices = list(indices)
        if name == "state":
            x = self._core.x
            return [float(x[i]) for i in indices]
        if name == "np_random_seed":
            seeds = self.np_random_seed
            return [seeds[i] for i in indices]
        if name in _SHARED_ATTRS:
            value = (
                {k: v for k, v in self.metadata.items() if k != "autoreset_mode"}
                if name == "metadata"
                else getattr(self, _SHARED_ATTRS[name])
            )
            return [value for _ in indices]
        if name in _SUB_ENV_METHODS:
            return [_SubEnvMethod(self, i, name) for i in indices]
        own = self._sub_env_attrs.get(name, {})
        missing = [i for i in indices if i not in own]
        if missing:
            raise AttributeError(
                f"sub-environment {missing[0]} of the LQRVectorEnv has no attribute {name!r}"
            )
        return [own[i] for i in indices]

    def _set_attr_at(self, indices: Sequence[int], name: str, values: Sequence[Any]) -> None:
        indices = list(indices)
        n = self.num_envs
        if name == "render_mode":
            if set(indices) != set(range(n)) or any(v != values[0] for v in values):
                raise ValueError(
                    "render_mode is shared by all sub-environments of an LQRVectorEnv: set "
                    f"it to one value for all {n} of them"
                )
            mode = values[0]
            if mode is not None and mode not in self.metadata["render_modes"]:
                raise ValueError(
                    f"render_mode must be None or one of {self.metadata['render_modes']}, "
                    f"got {mode!r}"
                )
            self.render_mode = mode
            return
        per_env = name in ("state", "np_random_seed")
        if per_env or name in _SHARED_ATTRS or name in _SUB_ENV_METHODS:
            kind = "per sub-environment" if per_env else "shared by all of them"
            raise AttributeError(
                f"{name!r} of the sub-environments of an LQRVectorEnv ({kind}) is read-only"
            )
        own = self._sub_env_attrs.setdefault(name, {})
        for i, v in zip(indices, values, strict=True):
            own[i] = v

    def _reset_each(
        self,
        indices: list[int],
        *,
        seed: int | None = None,
        options: dict[str, Any] | None = None,
    ) -> list[tuple[np.ndarray, dict[str, Any]]]:
        """``LQREnv.reset(seed=seed, options=options)`` of each sub-environment in
        ``indices``, in order, and of no other: its (observation, info)."""
        if seed is not None:
            seed = _seed64(seed)
        x0 = None
        if options:
            unknown = set(options) - {"x0"}
            if unknown:
                raise ValueError(
                    f"unknown reset options {sorted(unknown)}; the accepted option is 'x0'"
                )
            if options.get("x0") is not None:
                x0 = self._x0(_real("options['x0']", options["x0"]))
        n = self.num_envs
        # One reset of the core for distinct indices; one per index when one repeats (each
        # reset of a sub-environment continues its stream, or restarts it from the seed).
        rounds = [indices] if len(set(indices)) == len(indices) else [[i] for i in indices]
        out: list[tuple[np.ndarray, dict[str, Any]]] = []
        for group in rounds:
            mask = np.zeros(n, dtype=np.bool_)
            mask[group] = True
            seeds: list[int | None] = [seed if m else None for m in mask]
            obs, x = self._reset_selected(seeds, mask, x0)
            out.extend((obs[i].copy(), {"x": float(x[i])}) for i in group)
        return out

    def _frames(self, indices: Sequence[int]) -> list[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None for _ in indices]
        x, b = self._core.x, self._core.x_bound
        return [_frame(float(x[i]), b) for i in indices]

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
