"""A Griffe extension for the API reference: defaults named after a constant shown as their values.

The package writes many defaults as fields of a named constant (``alpha: float = FIG2.alpha``), so
that a value has one definition. Read statically, the reference would show the expression
``FIG2.alpha``, which tells a reader nothing; this extension imports the constant and shows the
value instead (``0.1``). Only plain values are substituted (numbers, strings, booleans, ``None``):
anything else keeps its expression.
"""

from __future__ import annotations

import importlib
import re
from typing import Any

import griffe

NAMED = re.compile(r"^([A-Z][A-Z0-9_]*)((?:\.[A-Za-z_]\w*)+)$")
"""A constant's field: ``NAME.field`` (or ``NAME.a.b``), the constant in upper case."""

PLAIN = (bool, int, float, str, type(None))


def _import(path: str) -> Any:
    """The object at the dotted ``path``: the longest importable module, then attributes."""
    parts = path.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            value: Any = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for name in parts[cut:]:
            value = getattr(value, name)
        return value
    raise ImportError(path)


def literal(expression: Any, scope: griffe.Object) -> str | None:
    """``repr`` of the value a ``NAME.field`` expression stands for in ``scope``'s module, or
    ``None`` where it is no such expression, does not resolve or is not a plain value."""
    match = NAMED.match(str(expression)) if expression is not None else None
    if match is None:
        return None
    head, fields = match.group(1), match.group(2)
    try:
        value = _import(scope.module.resolve(head))
        for name in fields[1:].split("."):
            value = getattr(value, name)
    except Exception:  # noqa: BLE001 - a name the build cannot reach keeps its expression
        return None
    return repr(value) if isinstance(value, PLAIN) else None


def substitute(obj: griffe.Object) -> None:
    """Replace, in ``obj`` and every object under it, the defaults :func:`literal` can evaluate."""
    for member in list(obj.members.values()):
        if member.is_alias:
            continue
        if member.is_function:
            for parameter in member.parameters:
                shown = literal(parameter.default, member)
                if shown is not None:
                    parameter.default = shown
        elif member.is_attribute:
            shown = literal(member.value, member)
            if shown is not None:
                member.value = shown
        elif member.is_class or member.is_module:
            substitute(member)


class LiteralDefaults(griffe.Extension):
    """Show ``NAME.field`` defaults as the values they stand for, once the package is loaded."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        substitute(pkg)
