"""Names that moved to another module stay importable from the old one, warning once.

A module whose public names moved sets ``__getattr__ = moved_names(__name__, {name: new_module})``:
an old import then resolves to the object in its new module and warns once per name with a
:class:`DeprecationWarning` naming the new place (the changelog lists each move).
"""

from __future__ import annotations

import importlib
import sys
import warnings
from collections.abc import Callable, Mapping
from typing import Any


def moved_names(module: str, moved: Mapping[str, str]) -> Callable[[str], Any]:
    """The module-level ``__getattr__`` of ``module`` for the names in ``moved`` (name -> module now)."""

    def __getattr__(name: str) -> Any:
        if name not in moved:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        # the names already warned about are the module's own ``_warned`` (tests reset it)
        warned = vars(sys.modules[module]).setdefault("_warned", set())
        if name not in warned:
            warned.add(name)
            warnings.warn(
                f"{module}.{name} moved to {moved[name]}.{name}; import it from there",
                DeprecationWarning,
                stacklevel=2,
            )
        return getattr(importlib.import_module(moved[name]), name)

    return __getattr__
