"""Gymnasium wrappers: :class:`TimeStep` re-times an environment that integrates with a
fixed step, so that any agent can be run at any dt (it lives in
:mod:`advantage_updating.envs.wrappers`)."""

from advantage_updating.envs.wrappers import TimeStep

__all__ = ["TimeStep"]
