"""A griffe extension for the compiled core's stub: a stub declares an overloaded function
by its `@overload` signatures alone (there is no implementation to follow them), which griffe
keeps aside as overloads of a function that never comes. This gives each such name a member
carrying those overloads, so that `advantage_updating.lqr_step` (re-exported from `_core`)
has its reference entry with both signatures.

And a compiled class's stub declares its constructor as `__new__` (pyo3's `#[new]`), while
mkdocstrings shows a class's signature from `__init__`: a stub class with a `__new__` and no
`__init__` gets an `__init__` of the same parameters (less `cls`), so that its entry shows
how to construct it.

And the docstrings' Sphinx roles (``:class:`~advantage_updating.LQREnv```, ``:func:`x```),
which Markdown would show as written, are shown as code: ``LQREnv``, ``x``."""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:func|class|meth|attr|data|mod|exc|obj|const):`(~?)([^`]+)`")


def _role(m: re.Match[str]) -> str:
    target = m.group(2)
    return f"`{target.rsplit('.', 1)[-1] if m.group(1) else target}`"


class StubOverloads(griffe.Extension):
    def _complete(self, obj: griffe.Module | griffe.Class) -> None:
        if obj.filepath is None or str(obj.filepath).endswith(".pyi") is False:
            return
        for name, overloads in list(obj.overloads.items()):
            if name in obj.members or not overloads:
                continue
            last = overloads[-1]
            function = griffe.Function(
                name,
                lineno=overloads[0].lineno,
                endlineno=last.endlineno,
                parameters=last.parameters,
                returns=last.returns,
                decorators=[],
                docstring=None,
                parent=obj,
            )
            function.overloads = list(overloads)
            obj.set_member(name, function)
            del obj.overloads[name]

    def on_module_members(self, *, mod: griffe.Module, **kwargs: Any) -> None:
        self._complete(mod)

    def on_class_members(self, *, cls: griffe.Class, **kwargs: Any) -> None:
        self._complete(cls)
        if cls.filepath is None or not str(cls.filepath).endswith(".pyi"):
            return
        new = cls.members.get("__new__")
        if new is None or "__init__" in cls.members or not isinstance(new, griffe.Function):
            return
        params = list(new.parameters)[1:]  # less cls
        self_param = griffe.Parameter("self", kind=griffe.ParameterKind.positional_or_keyword)
        init = griffe.Function(
            "__init__",
            lineno=new.lineno,
            endlineno=new.endlineno,
            parameters=griffe.Parameters(self_param, *params),
            returns="None",
            docstring=new.docstring,
            parent=cls,
        )
        cls.set_member("__init__", init)

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None and ":" in obj.docstring.value:
            obj.docstring.value = ROLE.sub(_role, obj.docstring.value)
