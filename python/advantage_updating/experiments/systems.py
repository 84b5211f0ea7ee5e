"""The n-dimensional systems the experiments know by name (:data:`LQ_SYSTEMS`)."""

from __future__ import annotations

from collections.abc import Callable

from advantage_updating._core import LinearQuadratic

__all__ = ["LQ_SYSTEMS", "RANDOM_ACTION_COSTS", "lq_system"]

#: The action costs c (R = c I) tried when choosing a random system whose optimal action
#: stays in the box (``random_4x2_r5``; the rule is tested).
RANDOM_ACTION_COSTS = (1, 2, 5, 10, 20, 50, 100)

#: The n-dimensional systems the experiments know by name: (what it is, its constructor
#: from (dt, gamma)). ``system=None`` everywhere means the paper's own 1-D learners.
LQ_SYSTEMS: dict[str, tuple[str, Callable[[float, float], LinearQuadratic]]] = {
    "paper": (
        "the paper's system, dx/dt = u, r = -x^2 - u^2, learned by the n-dimensional learners",
        lambda dt, gamma: LinearQuadratic.preset("paper", dt=dt, gamma=gamma),
    ),
    "paper_2x": (
        "two decoupled copies of the paper's system, dx/dt = u and r = -|x|^2 - |u|^2 in "
        "two dimensions: a coupled approximator (every weight of 4 x 4 and 2 x 2 symmetric "
        "matrices) on dynamics the paper's analysis covers",
        lambda dt, gamma: LinearQuadratic(
            ((0.0, 0.0), (0.0, 0.0)),
            ((1.0, 0.0), (0.0, 1.0)),
            ((1.0, 0.0), (0.0, 1.0)),
            ((1.0, 0.0), (0.0, 1.0)),
            dt=dt,
            gamma=gamma,
        ),
    ),
    "double_integrator": (
        "the double integrator dx1/dt = x2, dx2/dt = u, r = -(x1^2 + x2^2 + u^2) (the preset)",
        lambda dt, gamma: LinearQuadratic.preset("double_integrator", dt=dt, gamma=gamma),
    ),
    "double_integrator_r20": (
        "the double integrator with the action cost R = 20, r = -(x1^2 + x2^2 + 20 u^2): "
        "its optimal action stays in [-1, 1] on the protocol's states, as the paper's does",
        lambda dt, gamma: _with_action_cost(
            LinearQuadratic.preset("double_integrator", dt=dt, gamma=gamma), 20.0
        ),
    ),
    "random_4x2": (
        "the random 4-state, 2-input preset (seed 0): A, B with N(0, 1/4) entries, Q = I, R = I",
        lambda dt, gamma: LinearQuadratic.preset(
            "random", n_states=4, n_actions=2, seed=0, dt=dt, gamma=gamma
        ),
    ),
    "random_4x2_r5": (
        "a random 4-state, 2-input system whose optimal action stays in the box: the random "
        "preset's seed 7 with R = 5 I, the first seed of 0 to 29 for which some "
        f"R = c I, c in {RANDOM_ACTION_COSTS}, keeps -Kx in [-1, 1]^2 on [-1, 1]^4 (the "
        "smallest such c); seed 0's K keeps a row sum of |K| above 2.2 for every c",
        lambda dt, gamma: _with_action_cost(
            LinearQuadratic.preset("random", n_states=4, n_actions=2, seed=7, dt=dt, gamma=gamma),
            5.0,
        ),
    ),
}


def _with_action_cost(s: LinearQuadratic, scale: float) -> LinearQuadratic:
    """The system ``s`` with its action cost R scaled by ``scale``."""
    return LinearQuadratic(s.A, s.B, s.Q, scale * s.R, s.N, dt=s.dt, gamma=s.gamma)


def lq_system(name: str, dt: float, gamma: float = 0.9) -> LinearQuadratic:
    """The system of :data:`LQ_SYSTEMS` called ``name``, at (dt, gamma)."""
    try:
        build = LQ_SYSTEMS[name][1]
    except (KeyError, TypeError):
        raise ValueError(f"system must be one of {tuple(LQ_SYSTEMS)}, got {name!r}") from None
    return build(dt, gamma)
