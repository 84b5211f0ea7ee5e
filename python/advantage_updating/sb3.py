"""stable-baselines3 integration: :class:`LQRVecEnv` makes an ``LQRVectorEnv`` an SB3 ``VecEnv``.

stable-baselines3 is an optional dependency (``pip install advantage-updating[sb3]``);
only this module imports it.

SB3's vectorized API resets a finished environment inside the step that finished it and
returns the new episode's first observation, with the last one in
``info["terminal_observation"]`` and ``info["TimeLimit.truncated"]`` telling a time limit
from a real termination. :class:`LQRVecEnv` produces exactly what SB3's ``DummyVecEnv``
over :class:`~advantage_updating.LQREnv` produces with the same seeds (observations,
float32 rewards, dones and infos), from one Rust call per step.

    from stable_baselines3 import PPO
    from advantage_updating import LQRVectorEnv
    from advantage_updating.sb3 import LQRVecEnv

    venv = LQRVecEnv(LQRVectorEnv(64, dt=0.1, episode_time=3.0))
    model = PPO("MlpPolicy", venv, gamma=venv.step_discount)

Discount with ``gamma=venv.step_discount`` (gamma**dt, the per-step discount of eq. 19),
not with the per-second ``gamma``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from advantage_updating.vector import LQRVectorEnv

__all__ = ["LQRVecEnv", "make_vec_env"]

# Attributes that hold one value per sub-environment; every other attribute of the vector
# env is shared by all of them.
_PER_ENV_ATTRS = frozenset({"state"})


class LQRVecEnv(VecEnv):
    """An :class:`~advantage_updating.LQRVectorEnv` as a stable-baselines3 ``VecEnv``.

    Works in any autoreset mode of the wrapped env (``SAME_STEP`` is the cheapest: its
    resets happen inside the Rust step; the other modes get a masked reset after a step
    that ends episodes). ``seed(s)`` seeds sub-environment i with s + i at the next
    ``reset()``, as SB3's ``DummyVecEnv`` does; ``set_options`` accepts ``{"x0": x}``.

    The sub-environments share one configuration, so ``get_attr`` returns the vector env's
    attribute once per index (``"state"`` gives each sub-environment's own state),
    ``env_method`` calls a method of the vector env once and returns its result for each
    index, and ``set_attr`` refuses to change a subset. No gymnasium wrapper is applied to
    the sub-environments: ``env_is_wrapped`` is False for each.
    """

    def __init__(self, env: LQRVectorEnv) -> None:
        if not isinstance(env, LQRVectorEnv):
            raise TypeError(f"env must be an LQRVectorEnv, got {type(env).__name__}")
        self.env = env
        self._same_step = env.autoreset_mode == AutoresetMode.SAME_STEP
        self._actions: np.ndarray | None = None
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        # As DummyVecEnv: the sub-environment's metadata (the autoreset mode is internal).
        self.metadata = {k: v for k, v in env.metadata.items() if k != "autoreset_mode"}

    # -- the problem's parameters, for agents ---------------------------------------------

    @property
    def step_discount(self) -> float:
        """gamma**dt: pass it as the agent's ``gamma``."""
        return self.env.step_discount

    @property
    def dt(self) -> float:
        return self.env.dt

    # -- VecEnv API ----------------------------------------------------------------------

    def reset(self) -> VecEnvObs:
        seeds = list(self._seeds)
        options = self._options
        if any(options):
            obs = self._reset_with_options(seeds, options)
        else:
            obs, info = self.env.reset(seed=seeds)
            self.reset_infos = [{"x": float(x)} for x in info["x"]]
        self._reset_seeds()
        self._reset_options()
        return obs

    def _reset_with_options(
        self, seeds: list[int | None], options: list[dict[str, Any]]
    ) -> np.ndarray:
        for o in options:
            unknown = set(o) - {"x0"}
            if unknown:
                raise ValueError(
                    f"unknown reset options {sorted(unknown)}; the accepted option is 'x0'"
                )
        given = np.array([o.get("x0") is not None for o in options])
        x0 = np.array([float(o["x0"]) if g else 0.0 for o, g in zip(options, given, strict=True)])
        obs = np.empty((self.num_envs, 1), dtype=np.float32)
        x = np.empty(self.num_envs)
        for mask, opts in ((given, {"x0": x0}), (~given, {})):
            if mask.any():
                o, info = self.env.reset(seed=seeds, options={"reset_mask": mask, **opts})
                obs[mask] = o[mask]
                x[mask] = info["x"][mask]
        self.reset_infos = [{"x": float(v)} for v in x]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without a step_async() before it")
        actions, self._actions = self._actions, None
        obs, reward, terminated, truncated, info = self.env.step(actions)
        done = terminated | truncated
        x = info["x"]
        infos: list[dict[str, Any]] = [
            {"x": float(v), "TimeLimit.truncated": bool(tr and not te)}
            for v, te, tr in zip(x, terminated, truncated, strict=True)
        ]
        if done.any():
            ended = np.flatnonzero(done)
            if self._same_step:
                final_x = info["final_info"]["x"]
                for i in ended:
                    infos[i]["x"] = float(final_x[i])
                    infos[i]["terminal_observation"] = info["final_obs"][i].copy()
                    self.reset_infos[i] = {"x": float(x[i])}
            else:
                # The step returned the last observations: keep them, reset now.
                for i in ended:
                    infos[i]["terminal_observation"] = obs[i].copy()
                new_obs, new_info = self.env.reset(options={"reset_mask": done})
                obs[done] = new_obs[done]
                for i in ended:
                    self.reset_infos[i] = {"x": float(new_info["x"][i])}
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.env.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        return list(self.env.render())

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        idx = list(self._get_indices(indices))
        value = getattr(self.env, attr_name)
        if attr_name in _PER_ENV_ATTRS:
            return [value[i] for i in idx]
        return [value for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        idx = set(self._get_indices(indices))
        if idx != set(range(self.num_envs)):
            raise ValueError(
                "the sub-environments of an LQRVectorEnv share their attributes: "
                f"set_attr({attr_name!r}) must address all {self.num_envs} of them"
            )
        setattr(self.env, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        idx = list(self._get_indices(indices))
        result = getattr(self.env, method_name)(*method_args, **method_kwargs)
        return [result for _ in idx]

    def env_is_wrapped(
        self, wrapper_class: type[gymnasium.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def _get_indices(self, indices: VecEnvIndices) -> Iterable[int]:
        idx = list(super()._get_indices(indices))
        for i in idx:
            if not 0 <= i < self.num_envs:
                raise IndexError(f"sub-environment index {i} out of range [0, {self.num_envs})")
        return idx


def make_vec_env(num_envs: int, seed: int | None = None, **kwargs: Any) -> LQRVecEnv:
    """An :class:`LQRVecEnv` over ``LQRVectorEnv(num_envs, autoreset_mode=SAME_STEP, **kwargs)``.

    With ``seed``, sub-environment i is seeded with seed + i at the first ``reset()``.
    """
    kwargs.setdefault("autoreset_mode", AutoresetMode.SAME_STEP)
    venv = LQRVecEnv(LQRVectorEnv(num_envs, **kwargs))
    if seed is not None:
        venv.seed(seed)
    return venv


from advantage_updating.dau import DAU  # noqa: E402  (deep advantage updating, dau.py)

__all__ += ["DAU"]
