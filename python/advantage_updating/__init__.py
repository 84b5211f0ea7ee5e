"""Baird's advantage updating (1994) and Q-learning on the paper's exact LQR benchmark.

The numerics live in the Rust extension :mod:`advantage_updating._core`; this package adds
the gymnasium environment, experiments, plotting and the command line.
"""

from advantage_updating._core import (
    DT_MAX,
    AdvantageUpdating,
    LearnResult,
    LinearQuadratic,
    LQRSolution,
    QLearning,
    __version__,
    discount_integrals,
    lqr_step,
)
from advantage_updating.env import LQREnv
from advantage_updating.lq_env import LinearQuadraticEnv, LinearQuadraticVectorEnv
from advantage_updating.vector import LQRVectorEnv

__all__ = [
    "DT_MAX",
    "AdvantageUpdating",
    "LQREnv",
    "LQRSolution",
    "LQRVectorEnv",
    "LearnResult",
    "LinearQuadratic",
    "LinearQuadraticEnv",
    "LinearQuadraticVectorEnv",
    "QLearning",
    "__version__",
    "discount_integrals",
    "lqr_step",
]


def _register() -> None:
    import gymnasium

    from advantage_updating.env import ENV_ID

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point="advantage_updating.env:LQREnv",
            vector_entry_point="advantage_updating.vector:LQRVectorEnv",
            # The env truncates its own episodes after a fixed physical time, whose number
            # of steps depends on dt; a step-count TimeLimit would not. Each env gives its
            # number of steps in its own spec (LQREnv.spec).
            max_episode_steps=None,
        )
    if "advantage_updating/LinearQuadratic-v0" not in gymnasium.registry:
        gymnasium.register(
            id="advantage_updating/LinearQuadratic-v0",
            entry_point="advantage_updating.lq_env:LinearQuadraticEnv",
            vector_entry_point="advantage_updating.lq_env:LinearQuadraticVectorEnv",
            max_episode_steps=None,
        )


_register()
