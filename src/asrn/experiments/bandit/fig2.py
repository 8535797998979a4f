"""Moved: fig 2's parameters are the bandit's reference settings and live with the bandit env,
:data:`asrn.envs.bandit.FIG2` (class :class:`asrn.envs.bandit.Fig2Parameters`).

The old names stay importable from here, for scripts that use them: each warns once with a
:class:`DeprecationWarning` naming the new place.
"""

from __future__ import annotations

from asrn._moved import moved_names

_warned: set[str] = set()
__getattr__ = moved_names(__name__, {"FIG2": "asrn.envs.bandit", "Fig2Parameters": "asrn.envs.bandit"})


def __dir__() -> list[str]:
    return sorted([*globals(), "FIG2", "Fig2Parameters"])
