"""The command-line page, generated from the parser itself so that it cannot drift.

`docs/cli.md` holds the marker `<!-- cli-reference -->`; this hook replaces it with every
subcommand's description, usage and options, read from `advantage_updating.cli.
build_parser()` (or, where the package has no `cli` module yet, from the parser that
`advantage_updating.__main__._parser()` returns first)."""

from __future__ import annotations

import argparse
import importlib
import re
from typing import Any

from mkdocs.exceptions import PluginError

MARKER = "<!-- cli-reference -->"


def build_parser() -> argparse.ArgumentParser:
    try:
        cli = importlib.import_module("advantage_updating.cli")
    except ModuleNotFoundError as e:
        if e.name != "advantage_updating.cli":
            raise
    else:
        return cli.build_parser()
    main = importlib.import_module("advantage_updating.__main__")
    built: Any = main._parser()
    return built[0] if isinstance(built, tuple) else built


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _help_of(parser: argparse.ArgumentParser) -> dict[str, str]:
    out: dict[str, str] = {}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for choice in action._choices_actions:
                out[choice.dest] = choice.help or ""
    return out


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _option(action: argparse.Action, parser: argparse.ArgumentParser) -> tuple[str, str, str]:
    if action.option_strings:
        name = ", ".join(f"`{s}`" for s in action.option_strings)
    else:
        name = f"`{action.metavar or action.dest}`"
    if action.choices is not None and not isinstance(action, argparse._SubParsersAction):
        value = " \\| ".join(f"`{c}`" for c in action.choices)
    elif action.nargs == 0:
        value = "(flag)"
    else:
        value = f"`{action.metavar or action.dest.upper()}`"
    helptext = action.help or ""
    if "%(" in helptext:
        helptext = helptext % {**vars(action), "prog": parser.prog}
    return name, value, helptext


def _usage(parser: argparse.ArgumentParser) -> str:
    usage = parser.format_usage().strip()
    usage = re.sub(r"^usage:\s*", "", usage)
    return re.sub(r"\s+", " ", usage)


def reference() -> str:
    parser = build_parser()
    parts = [
        f"`{parser.prog}`: {parser.description}",
        "",
        "```text",
        _usage(parser),
        "```",
        "",
    ]
    helps = _help_of(parser)
    for name, sub in _subcommands(parser).items():
        parts += [f"## `{name}`", "", f"*{_cell(helps.get(name, ''))}*", ""]
        if sub.description:
            parts += [sub.description, ""]
        parts += ["```text", _usage(sub), "```", ""]
        rows = [_option(a, sub) for a in sub._actions if not isinstance(a, argparse._HelpAction)]
        if rows:
            parts += ["| option | value | what it does |", "|---|---|---|"]
            parts += [f"| {n} | {v} | {_cell(h)} |" for n, v, h in rows]
            parts.append("")
        groups = [g for g in sub._mutually_exclusive_groups if len(g._group_actions) > 1]
        for g in groups:
            names = ", ".join(f"`{a.option_strings[0]}`" for a in g._group_actions)
            parts += [f"{names}: at most one of them.", ""]
    return "\n".join(parts)


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    if MARKER not in markdown:
        return markdown
    try:
        generated = reference()
    except Exception as e:  # the build must say why, not render a stale page
        raise PluginError(f"could not generate the CLI reference: {e!r}") from e
    return markdown.replace(MARKER, generated)
