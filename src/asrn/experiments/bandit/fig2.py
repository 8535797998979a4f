"""Moved: fig 2's parameters are the bandit's reference settings and live with the bandit env,
:data:`asrn.envs.bandit.FIG2` (class :class:`asrn.envs.bandit.Fig2Parameters`).

The old names stay importable from here, for scripts that use them: each warns once with a
:class:`DeprecationWarning` naming the new place.
"""

from __future__ import annotations

import warnings
from typing import Any

_MOVED = ("FIG2", "Fig2Parameters")
_warned: set[str] = set()


def __getattr__(name: str) -> Any:
    if name not in _MOVED:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    if name not in _warned:
        _warned.add(name)
        warnings.warn(
            f"asrn.experiments.bandit.fig2.{name} moved to asrn.envs.bandit.{name}; import it from there",
            DeprecationWarning,
            stacklevel=2,
        )
    from asrn.envs import bandit

    return getattr(bandit, name)


def __dir__() -> list[str]:
    return sorted([*globals(), *_MOVED])
