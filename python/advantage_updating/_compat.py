"""The package's former module paths, before it was arranged in rooms, kept importable.

Pickles name a class by the module that defined it (``advantage_updating.env.LQREnv``,
``advantage_updating.lq_env.LinearQuadraticEnv``), and so do old imports. The finder below
answers for exactly the paths in :data:`MOVED`, and only when one is imported: it makes an
alias module whose attributes are those of the modules now holding that code, so that
``import advantage_updating`` loads none of them. (The former ``advantage_updating.dau``,
``.experiments``, ``.sb3`` and ``.wrappers`` are still modules: they need no alias.)
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import types
from collections.abc import Sequence
from typing import Any

#: Each former module, and the modules that now hold what it held (searched in order).
MOVED: dict[str, tuple[str, ...]] = {
    "advantage_updating.env": ("advantage_updating.envs.single",),
    "advantage_updating.vector": ("advantage_updating.envs.vector",),
    "advantage_updating.lq_env": (
        "advantage_updating.envs.single",
        "advantage_updating.envs.vector",
        "advantage_updating.envs.systems",
    ),
    "advantage_updating.reproduce": ("advantage_updating.experiments.reproduce",),
    "advantage_updating.lq": ("advantage_updating.experiments.lq",),
    "advantage_updating.deep": ("advantage_updating.experiments.deep",),
    "advantage_updating.meanfield": ("advantage_updating.experiments.meanfield",),
}


class _Alias(types.ModuleType):
    """A former module: its attributes are those of ``targets``, the first that has one."""

    def __init__(self, name: str, targets: Sequence[types.ModuleType]) -> None:
        super().__init__(name, f"Moved: see {', '.join(t.__name__ for t in targets)}.")
        self._targets = tuple(targets)
        self.__all__ = [n for t in targets for n in getattr(t, "__all__", ())]

    def __getattr__(self, name: str) -> Any:
        for target in self._targets:
            try:
                return getattr(target, name)
            except AttributeError:
                pass
        raise AttributeError(f"module {self.__name__!r} has no attribute {name!r}")

    def __dir__(self) -> list[str]:
        return sorted({n for t in self._targets for n in dir(t)} | set(super().__dir__()))


class _Loader(importlib.abc.Loader):
    def create_module(self, spec: importlib.machinery.ModuleSpec) -> types.ModuleType:
        targets = [importlib.import_module(t) for t in MOVED[spec.name]]
        return _Alias(spec.name, targets)

    def exec_module(self, module: types.ModuleType) -> None:
        pass


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: types.ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, _Loader())


def install() -> None:
    """Puts the finder on ``sys.meta_path`` (once): after the path finders, which find the
    package's real modules first."""
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.append(_Finder())
