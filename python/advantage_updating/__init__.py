"""Baird's advantage updating (1994) and Q-learning on the paper's exact LQR benchmark.

The numerics live in the Rust extension :mod:`advantage_updating._core`; this package adds,
each in its room: the gymnasium environments and the SB3 adapter
(:mod:`advantage_updating.envs`), deep advantage updating (:mod:`advantage_updating.dau`),
the experiments (:mod:`advantage_updating.experiments`), plotting
(:mod:`advantage_updating.plotting`) and the command line (:mod:`advantage_updating.cli`).
:mod:`advantage_updating.sb3` gathers the stable-baselines3 integration in one import.
"""

from advantage_updating._compat import install as _install_former_paths
from advantage_updating._core import (
    DT_MAX,
    AdvantageLearning,
    AdvantageUpdating,
    LearnResult,
    LinearQuadratic,
    LQRSolution,
    QLearning,
    __version__,
    discount_integrals,
    lqr_step,
)
from advantage_updating.envs import (
    LinearQuadraticEnv,
    LinearQuadraticVectorEnv,
    LQREnv,
    LQRVectorEnv,
)

__all__ = [
    "DT_MAX",
    "AdvantageLearning",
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

    from advantage_updating.envs.single import (
        ENTRY_POINT,
        ENV_ID,
        LQ_ENTRY_POINT,
        LQ_ENV_ID,
        LQ_VECTOR_ENTRY_POINT,
        VECTOR_ENTRY_POINT,
    )

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point=ENTRY_POINT,
            vector_entry_point=VECTOR_ENTRY_POINT,
            # The env truncates its own episodes after a fixed physical time, whose number
            # of steps depends on dt; a step-count TimeLimit would not. Each env gives its
            # number of steps in its own spec (LQREnv.spec).
            max_episode_steps=None,
        )
    if LQ_ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=LQ_ENV_ID,
            entry_point=LQ_ENTRY_POINT,
            vector_entry_point=LQ_VECTOR_ENTRY_POINT,
            max_episode_steps=None,  # as LQR-v0: each env's own spec gives it
        )


_register()
_install_former_paths()
