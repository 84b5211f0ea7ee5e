"""The system of a :class:`~advantage_updating.LinearQuadraticEnv`: a
:class:`~advantage_updating.LinearQuadratic` as given, or a named preset."""

from __future__ import annotations

from advantage_updating._core import LinearQuadratic
from advantage_updating.envs import _checks as checks

__all__ = ["PRESETS", "make_system"]

PRESETS = ("paper", "double_integrator", "random")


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
    dt = 0.03 if dt is None else checks.real("dt", dt)
    gamma = 0.9 if gamma is None else checks.real("gamma", gamma)
    n_states = checks.int_or_none("n_states", n_states)
    n_actions = checks.int_or_none("n_actions", n_actions)
    seed = checks.int_or_none("system_seed", system_seed)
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
            seed=0 if seed is None else checks.seed64(seed),
        )
    if system not in PRESETS:
        raise ValueError(f"unknown system {system!r}; the presets are {list(PRESETS)}")
    if n_states is not None or n_actions is not None or seed is not None:
        raise ValueError(
            f"n_states, n_actions and system_seed are for system='random', not {system!r}"
        )
    return LinearQuadratic.preset(system, dt=dt, gamma=gamma)
