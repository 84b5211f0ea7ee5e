"""The public API, name by name: every module of the package whose path has no part starting
with "_" is public, defines ``__all__``, and exports exactly the names listed for it in
``tests/public_api.txt``. A name gone from a module fails here (an accidental removal
breaks users); a new one fails too, until it is added to the list on purpose."""

from __future__ import annotations

import importlib
import pkgutil
from pathlib import Path

import advantage_updating

LIST = Path(__file__).with_name("public_api.txt")


def public_modules() -> list[str]:
    names = ["advantage_updating"]
    for info in pkgutil.walk_packages(advantage_updating.__path__, "advantage_updating."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return sorted(names)


def exported() -> dict[str, list[str]]:
    api = {}
    for name in public_modules():
        module = importlib.import_module(name)
        assert hasattr(module, "__all__"), f"public module {name} defines no __all__"
        names = list(module.__all__)
        assert len(names) == len(set(names)), f"{name}.__all__ lists a name twice"
        missing = [n for n in names if not hasattr(module, n)]
        assert not missing, f"{name}.__all__ lists names it does not have: {missing}"
        api[name] = sorted(names)
    return api


def listed() -> dict[str, list[str]]:
    api: dict[str, list[str]] = {}
    for line in LIST.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            module, name = line.split()
            api.setdefault(module, []).append(name)
    return api


def as_lines(api: dict[str, list[str]]) -> set[str]:
    return {f"{module} {name}" for module, names in api.items() for name in names}


def test_the_public_api_is_the_listed_one() -> None:
    now, then = as_lines(exported()), as_lines(listed())
    removed, added = sorted(then - now), sorted(now - then)
    assert not removed, (
        "names removed from the public API (users import them; restore them, or, if the "
        f"removal is deliberate, delete their lines from {LIST.name}):\n  " + "\n  ".join(removed)
    )
    assert not added, (
        f"new public names: if deliberate, add these lines to tests/{LIST.name} (or keep the "
        "name out of its module's __all__):\n  " + "\n  ".join(added)
    )


def test_every_top_level_name_is_the_one_of_its_room() -> None:
    """The top-level names are the rooms' own objects, not copies."""
    from advantage_updating import _core, envs

    for name in advantage_updating.__all__:
        value = getattr(advantage_updating, name)
        home = envs if hasattr(envs, name) else _core
        assert value is getattr(home, name), name


def test_the_cli_parser_is_public_and_walks_its_subcommands() -> None:
    import argparse

    from advantage_updating.cli import build_parser

    parser = build_parser()
    assert isinstance(parser, argparse.ArgumentParser) and parser.prog == "advantage-updating"
    [sub] = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    assert sorted(sub.choices) == ["deep", "lq", "reproduce", "solve"]
    assert all(isinstance(p, argparse.ArgumentParser) for p in sub.choices.values())
