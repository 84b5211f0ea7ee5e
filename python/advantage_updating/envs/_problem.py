"""What the paper calls the problem, as properties of every environment: read from the Rust
core ``self._core`` (and the system), shared by the single and the vector environments of
both systems."""

from __future__ import annotations

from typing import Any

from advantage_updating._core import LinearQuadratic, LQRSolution


class _Problem:
    """The properties every environment has. ``_timing`` is what holds dt, gamma and the
    step discount: the core for the paper's system, the :class:`LinearQuadratic` else."""

    _core: Any

    @property
    def _timing(self) -> Any:
        return self._core

    @property
    def dt(self) -> float:
        return self._timing.dt

    @property
    def gamma(self) -> float:
        return self._timing.gamma

    @property
    def reward_noise_std(self) -> float:
        return self._core.reward_noise_std

    @property
    def step_discount(self) -> float:
        """gamma**dt: the discount per step, the ``gamma`` to give a discrete-time agent."""
        return self._timing.step_discount

    @property
    def max_episode_steps(self) -> int | None:
        """Steps per episode, ``ceil(episode_time / dt)``, or ``None`` without a limit."""
        return self._core.max_episode_steps

    @property
    def x_bound(self) -> float:
        return self._core.x_bound


class _PaperProblem(_Problem):
    """The paper's one-dimensional system, whose core knows dt and gamma."""

    @property
    def solution(self) -> LQRSolution:
        """The exact optimal solution (k1, k2, k3) for this env's dt and gamma."""
        return LQRSolution(self._core.dt, self._core.gamma)


class _SystemProblem(_Problem):
    """A :class:`LinearQuadratic` system ``self._system``."""

    _system: LinearQuadratic

    @property
    def _timing(self) -> LinearQuadratic:
        return self._system

    @property
    def system(self) -> LinearQuadratic:
        """The system, with its exact one-step model and optimal solution (K, P, S)."""
        return self._system
