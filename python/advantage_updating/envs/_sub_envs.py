"""The sub-environments of a vector environment (:class:`~advantage_updating.LQRVectorEnv`,
:class:`~advantage_updating.LinearQuadraticVectorEnv`), one at a time: ``call``,
``get_attr`` and ``set_attr`` as :class:`gymnasium.vector.SyncVectorEnv` has them (and
through them the SB3 adapter's per-index ``env_method``, ``get_attr`` and ``set_attr``),
acting on sub-environment i, a row of the Rust core, as if it were its single environment
(``LQREnv``, ``LinearQuadraticEnv``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from advantage_updating.envs import _checks as checks

if TYPE_CHECKING:
    from advantage_updating.envs.vector import _VectorEnv

# Attributes every sub-environment shares, by the vector env's attribute that holds them
# (and each system's own, ``_sub_env_problem``: the paper's ``solution``, a system's
# ``system``).
_SHARED_ATTRS = {
    "dt": "dt",
    "gamma": "gamma",
    "reward_noise_std": "reward_noise_std",
    "step_discount": "step_discount",
    "max_episode_steps": "max_episode_steps",
    "x_bound": "x_bound",
    "render_mode": "render_mode",
    "observation_space": "single_observation_space",
    "action_space": "single_action_space",
    "metadata": "metadata",
}

# The single environment's methods a sub-environment has.
_SUB_ENV_METHODS = frozenset(
    {"reset", "step", "render", "close", "get_wrapper_attr", "set_wrapper_attr", "has_wrapper_attr"}
)


class _SubEnvMethod:
    """Method ``name`` of sub-environment ``index`` of ``env``, as ``get_attr`` returns it."""

    def __init__(self, env: _VectorEnv, index: int, name: str) -> None:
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
                f"the sub-environments of an {type(env).__name__} step together: call its step() "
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
    env: _VectorEnv, i: int, name: str, value: Any, *, force: bool = True
) -> bool:
    # gymnasium's Env.set_wrapper_attr: set it, unless force is False and it is absent.
    if not force:
        try:
            env._get_attr_at([i], name)
        except AttributeError:
            return False
    env._set_attr_at([i], name, [value])
    return True


class _SubEnvironments:
    """The per-sub-environment access of every vector environment (a base of
    :class:`~advantage_updating.envs.vector._VectorEnv`)."""

    #
    # SyncVectorEnv's call / get_attr / set_attr, and through them the SB3 adapter's
    # per-index env_method / get_attr / set_attr, act on sub-environments as single-env
    # objects. Here sub-environment i is a row of the core: each call acts on exactly the
    # sub-environments it addresses and gives one result per sub-environment.

    # The problem's attributes every sub-environment shares, beyond _SHARED_ATTRS.
    _sub_env_problem: tuple[str, ...] = ()

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Calls method ``name`` of every sub-environment (or reads attribute ``name``), as
        :meth:`gymnasium.vector.SyncVectorEnv.call`: one result per sub-environment.

        The sub-environments' methods are their single environment's ``reset``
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
        ``x_bound``, ``solution`` (``LQRVectorEnv``) or ``system``
        (``LinearQuadraticVectorEnv``), ``render_mode``, ``observation_space`` and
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
        and the methods are read-only (AttributeError), as the first two kinds are on a
        single environment.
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
            return [sub_env_state(x, i) for i in indices]
        if name == "np_random_seed":
            seeds = self.np_random_seed
            return [seeds[i] for i in indices]
        if name in _SHARED_ATTRS or name in self._sub_env_problem:
            value = (
                {k: v for k, v in self.metadata.items() if k != "autoreset_mode"}
                if name == "metadata"
                else getattr(self, _SHARED_ATTRS.get(name, name))
            )
            return [value for _ in indices]
        if name in _SUB_ENV_METHODS:
            return [_SubEnvMethod(self, i, name) for i in indices]
        own = self._sub_env_attrs.get(name, {})
        missing = [i for i in indices if i not in own]
        if missing:
            raise AttributeError(
                f"sub-environment {missing[0]} of the {type(self).__name__} has no attribute "
                f"{name!r}"
            )
        return [own[i] for i in indices]

    def _set_attr_at(self, indices: Sequence[int], name: str, values: Sequence[Any]) -> None:
        indices = list(indices)
        n = self.num_envs
        if name == "render_mode":
            if set(indices) != set(range(n)) or any(v != values[0] for v in values):
                raise ValueError(
                    f"render_mode is shared by all sub-environments of an {type(self).__name__}: "
                    f"set it to one value for all {n} of them"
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
        shared = name in _SHARED_ATTRS or name in self._sub_env_problem
        if per_env or shared or name in _SUB_ENV_METHODS:
            kind = "per sub-environment" if per_env else "shared by all of them"
            raise AttributeError(
                f"{name!r} of the sub-environments of an {type(self).__name__} ({kind}) is "
                "read-only"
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
        """The single environment's ``reset(seed=seed, options=options)`` of each
        sub-environment in ``indices``, in order, and of no other: its (observation, info)."""
        if seed is not None:
            seed = checks.seed64(seed)
        x0 = checks.x0_option(options)
        if x0 is not None:
            x0 = self._x0(self._single_x0(x0))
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
            out.extend((obs[i].copy(), {"x": sub_env_state(x, i)}) for i in group)
        return out


def sub_env_state(x: np.ndarray, i: int) -> Any:
    """Sub-environment i's state as its single environment gives it: a float (1-D) or a
    new float64 array (n-dimensional)."""
    return x[i].copy() if x.ndim > 1 else float(x[i])
