"""stable-baselines3 integration, in one import: the SB3 ``VecEnv`` adapter :class:`LQRVecEnv`
and :func:`make_vec_env` (from :mod:`advantage_updating.envs.sb3`) and the deep advantage
updating algorithm :class:`DAU` (from :mod:`advantage_updating.dau`).

stable-baselines3 is an optional dependency (``pip install advantage-updating[sb3]``).

    from stable_baselines3 import PPO
    from advantage_updating import LQRVectorEnv
    from advantage_updating.sb3 import LQRVecEnv

    venv = LQRVecEnv(LQRVectorEnv(64, dt=0.1, episode_time=3.0))
    model = PPO("MlpPolicy", venv, gamma=venv.step_discount)

Discount with ``gamma=venv.step_discount`` (gamma**dt, the per-step discount of eq. 19),
not with the per-second ``gamma``.
"""

# The extra is checked before its modules are imported (hence E402 below).
# ruff: noqa: E402
from advantage_updating._extras import require

require("sb3", "advantage_updating.sb3")

from advantage_updating.dau import DAU
from advantage_updating.envs.sb3 import LQRVecEnv, make_vec_env

__all__ = ["DAU", "LQRVecEnv", "make_vec_env"]
