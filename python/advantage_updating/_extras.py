"""The optional dependencies: a module that needs an extra checks for it first, so that
without it the user reads which extra to install, not a bare ModuleNotFoundError."""

from __future__ import annotations

import importlib.util

__all__ = ["require"]

#: The modules each extra of pyproject.toml provides, as imported.
EXTRAS = {"sb3": ("torch", "stable_baselines3")}


def require(extra: str, needed_by: str) -> None:
    """Raises ModuleNotFoundError naming ``pip install advantage-updating[extra]`` when a
    module of ``extra`` cannot be imported by ``needed_by``."""
    for module in EXTRAS[extra]:
        try:
            found = importlib.util.find_spec(module) is not None
        except (ImportError, ValueError):  # a finder that refuses it, or a broken entry
            found = False
        if not found:
            raise ModuleNotFoundError(
                f"{needed_by} needs {module}, from the {extra!r} extra: "
                f'pip install "advantage-updating[{extra}]"',
                name=module,
            )
