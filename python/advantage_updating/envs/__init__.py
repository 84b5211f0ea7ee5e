"""The environments: the paper's one-dimensional benchmark and any linear quadratic system,
each as a single and a vector gymnasium environment, the :class:`TimeStep` wrapper, and (in
:mod:`advantage_updating.envs.sb3`, which imports stable-baselines3) the SB3 adapter.

- :mod:`~advantage_updating.envs.single`: :class:`LQREnv` and :class:`LinearQuadraticEnv`;
- :mod:`~advantage_updating.envs.vector`: :class:`LQRVectorEnv` and
  :class:`LinearQuadraticVectorEnv`;
- ``_problem``, ``_checks``, ``_render``, ``_sub_envs``: what they share (the problem's
  properties, the argument checks, the frames) and the per-sub-environment access of
  ``LQRVectorEnv``; :mod:`~advantage_updating.envs.systems`: the systems by name;
- :mod:`~advantage_updating.envs.wrappers`: :class:`TimeStep`, any fixed-step env at any dt.
"""

from advantage_updating.envs.single import ENV_ID, LinearQuadraticEnv, LQREnv
from advantage_updating.envs.vector import LinearQuadraticVectorEnv, LQRVectorEnv
from advantage_updating.envs.wrappers import TimeStep

__all__ = [
    "ENV_ID",
    "LQREnv",
    "LQRVectorEnv",
    "LinearQuadraticEnv",
    "LinearQuadraticVectorEnv",
    "TimeStep",
]
