"""stable-baselines3 adapter: :class:`LQRVecEnv` makes a vector environment of this package
(``LQRVectorEnv`` or ``LinearQuadraticVectorEnv``) an SB3 ``VecEnv``.

stable-baselines3 is an optional dependency (``pip install advantage-updating[sb3]``);
only this module and :mod:`advantage_updating.dau` import it. Import both from
:mod:`advantage_updating.sb3`.

SB3's vectorized API resets a finished environment inside the step that finished it and
returns the new episode's first observation, with the last one in
``info["terminal_observation"]`` and ``info["TimeLimit.truncated"]`` telling a time limit
from a real termination. :class:`LQRVecEnv` produces exactly what SB3's ``DummyVecEnv``
over the single environments (:class:`~advantage_updating.LQREnv`,
:class:`~advantage_updating.LinearQuadraticEnv`) produces with the same seeds
(observations, float32 rewards, dones and infos), from one Rust call per step.

    from stable_baselines3 import PPO
    from advantage_updating import LQRVectorEnv
    from advantage_updating.sb3 import LQRVecEnv

    venv = LQRVecEnv(LQRVectorEnv(64, dt=0.1, episode_time=3.0))
    model = PPO("MlpPolicy", venv, gamma=venv.step_discount)
    # any linear quadratic system, as LinearQuadraticVectorEnv takes it:
    venv = make_vec_env(64, system="double_integrator", dt=0.1, episode_time=3.0)

Discount with ``gamma=venv.step_discount`` (gamma**dt, the per-step discount of eq. 19),
not with the per-second ``gamma``.
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode

# The extra is checked before its modules are imported (hence E402 below).
# ruff: noqa: E402
from advantage_updating._extras import require

require("sb3", "advantage_updating.sb3")

from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from advantage_updating.envs._checks import SEED_LIMIT, seed64, x0_option
from advantage_updating.envs._sub_envs import sub_env_state
from advantage_updating.envs.vector import LinearQuadraticVectorEnv, LQRVectorEnv, _VectorEnv

__all__ = ["LQRVecEnv", "make_vec_env"]


class LQRVecEnv(VecEnv):
    """A vector environment of this package (:class:`~advantage_updating.LQRVectorEnv` or
        :class:`~advantage_updating.LinearQuadraticVectorEnv`) as a stable-baselines3 ``VecEnv``.

        Works in any autoreset mode of the wrapped env (``SAME_STEP`` is the cheapest: its
        resets happen inside the Rust step; the other modes get a masked reset after a step
        that ends episodes). ``seed(s)`` seeds sub-environment i with s + i at the next
        ``reset()``, as SB3's ``DummyVecEnv`` does; ``set_options`` accepts ``{"x0": x}`` (a
    state of the single environment: a number, or an array of shape (n,)).

        ``get_attr``, ``set_attr`` and ``env_method`` act on exactly the sub-environments
        addressed, as ``DummyVecEnv``'s do on its single-env objects, with one result per index
        (see :meth:`LQRVectorEnv.get_attr <advantage_updating.LQRVectorEnv.get_attr>` for which
        attributes are each sub-environment's own and which are shared: a shared one, such as
        ``render_mode``, can only be set for all). ``env_method("reset", ...)`` resets only the
        addressed sub-environments; ``env_method("step", ...)`` is refused, since the
        sub-environments step together. No gymnasium wrapper is applied to the
        sub-environments: ``env_is_wrapped`` is False for each.
    """

    def __init__(self, env: LQRVectorEnv | LinearQuadraticVectorEnv) -> None:
        if not isinstance(env, _VectorEnv):
            raise TypeError(
                "env must be an LQRVectorEnv or a LinearQuadraticVectorEnv, "
                f"got {type(env).__name__}"
            )
        self.env = env
        self._same_step = env.autoreset_mode == AutoresetMode.SAME_STEP
        self._actions: np.ndarray | None = None
        self._waiting = False  # a step_async() has not been collected yet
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

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seeds sub-environment i with ``seed + i`` at the next ``reset()``; checked here,
        so that a bad seed is refused by this call rather than by a later reset."""
        if seed is not None:
            s = seed64(seed)
            if s + self.num_envs > SEED_LIMIT:
                raise ValueError(
                    f"seed + num_envs - 1 must be < 2**64 (env i gets seed + i), got seed={s}"
                )
            seed = s
        return super().seed(seed)

    def reset(self) -> VecEnvObs:
        seeds = list(self._seeds)
        options = self._options
        if any(options):
            obs = self._reset_with_options(seeds, options)
        else:
            obs, info = self.env.reset(seed=seeds)
            x = info["x"]
            self.reset_infos = [{"x": sub_env_state(x, i)} for i in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def _reset_with_options(
        self, seeds: list[int | None], options: list[dict[str, Any]]
    ) -> np.ndarray:
        given = np.array([x0_option(o) is not None for o in options])  # refuses others
        # The core's x0 array: one state per sub-environment (those without x0: unused).
        x0 = np.zeros(self.env.state.shape)
        for i in np.flatnonzero(given):
            x0[i] = self.env._single_x0(options[i]["x0"])
        obs = np.empty(self.env.observation_space.shape, dtype=np.float32)  # type: ignore[arg-type]
        x = np.empty(x0.shape)
        # Two masked resets of the core, which together reset every sub-environment: not
        # through env.reset, which refuses a partial first reset.
        checked = self.env._seeds(seeds)
        for mask, rows in ((given, x0), (~given, None)):
            if mask.any():
                o, new_x = self.env._reset_selected(checked, mask, rows)
                obs[mask] = o[mask]
                x[mask] = new_x[mask]
        self.reset_infos = [{"x": sub_env_state(x, i)} for i in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions
        self._waiting = True

    def step_wait(self) -> VecEnvStepReturn:
        if not self._waiting:
            raise RuntimeError("step_wait() called without a step_async() before it")
        actions, self._actions, self._waiting = self._actions, None, False
        obs, reward, terminated, truncated, info = self.env.step(actions)
        done = terminated | truncated
        x = info["x"]
        infos: list[dict[str, Any]] = [
            {"x": sub_env_state(x, i), "TimeLimit.truncated": bool(tr and not te)}
            for i, (te, tr) in enumerate(zip(terminated, truncated, strict=True))
        ]
        if done.any():
            ended = np.flatnonzero(done)
            if self._same_step:
                final_x = info["final_info"]["x"]
                for i in ended:
                    infos[i]["x"] = sub_env_state(final_x, i)
                    infos[i]["terminal_observation"] = info["final_obs"][i].copy()
                    self.reset_infos[i] = {"x": sub_env_state(x, i)}
            else:
                # The step returned the last observations: keep them, reset now.
                for i in ended:
                    infos[i]["terminal_observation"] = obs[i].copy()
                new_obs, new_info = self.env.reset(options={"reset_mask": done})
                obs[done] = new_obs[done]
                for i in ended:
                    self.reset_infos[i] = {"x": sub_env_state(new_info["x"], i)}
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.env.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        return list(self.env.render())

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self.env._get_attr_at(self._get_indices(indices), attr_name)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        idx = self._get_indices(indices)
        self.env._set_attr_at(idx, attr_name, [value] * len(idx))

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        return self.env._call_at(
            self._get_indices(indices), method_name, method_args, method_kwargs, methods_only=True
        )

    def env_is_wrapped(
        self, wrapper_class: type[gymnasium.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        # No gymnasium wrapper stands between a sub-environment and the adapter.
        return [False for _ in self._get_indices(indices)]

    def _get_indices(self, indices: VecEnvIndices) -> list[int]:
        """The addressed sub-environments, negative indices counted from the end (as
        DummyVecEnv's list of envs counts them)."""
        n = self.num_envs
        if indices is None:
            return list(range(n))
        items = [indices] if isinstance(indices, numbers.Integral) else list(indices)
        idx = []
        for i in items:
            if isinstance(i, bool) or not isinstance(i, numbers.Integral):
                raise TypeError(f"sub-environment indices must be ints, got {type(i).__name__}")
            if not -n <= i < n:
                raise IndexError(f"sub-environment index {i} out of range [-{n}, {n})")
            idx.append(int(i) % n)
        return idx


def make_vec_env(num_envs: int, seed: int | None = None, **kwargs: Any) -> LQRVecEnv:
    """An :class:`LQRVecEnv` over ``LQRVectorEnv(num_envs, autoreset_mode=SAME_STEP,
    **kwargs)``, or, when ``kwargs`` name a ``system`` (a preset name or a
    :class:`~advantage_updating.LinearQuadratic`), over
    ``LinearQuadraticVectorEnv(num_envs, autoreset_mode=SAME_STEP, **kwargs)``.

    With ``seed``, sub-environment i is seeded with seed + i at the first ``reset()``.
    """
    kwargs.setdefault("autoreset_mode", AutoresetMode.SAME_STEP)
    cls = LinearQuadraticVectorEnv if "system" in kwargs else LQRVectorEnv
    venv = LQRVecEnv(cls(num_envs, **kwargs))
    if seed is not None:
        venv.seed(seed)
    return venv
