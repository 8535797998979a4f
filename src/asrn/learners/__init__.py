"""Learners that use ASRN: the tabular Q-learner, and Stable-Baselines3's deep learners with ASRN.

The deep learners need the ``deep`` extra (torch, stable-baselines3, sb3-contrib) and are imported
lazily: importing :mod:`asrn.learners` does not import torch until one of ``ASRNDQN``, ``ASRNQRDQN``,
``ASRNPPO``, ``ASRNA2C``, ``ASRNSAC``, ``ASRNTD3`` or :func:`asrn_off_policy` is used. Without the
extra, using one raises :class:`ModuleNotFoundError` with a one-line message naming the install.
"""

from __future__ import annotations

import importlib
from typing import Any

from asrn.learners.calibration import EarlyFitWarning, calibration_for
from asrn.learners.tabular import TabularConfig, TabularQAgent, TabularRun, optimal_q, run_tabular

_DEEP = {
    "ASRNDQN": "asrn.learners.dqn",
    "ASRNQRDQN": "asrn.learners.qrdqn",
    "ASRNPPO": "asrn.learners.onpolicy",
    "ASRNA2C": "asrn.learners.onpolicy",
    "ASRNSAC": "asrn.learners.sac",
    "ASRNTD3": "asrn.learners.td3",
    "asrn_off_policy": "asrn.learners.generic",
    "TDBatch": "asrn.learners._sb3",
}
DEEP_MODULES = ("torch", "stable_baselines3", "sb3_contrib")
"""The top-level modules the deep extra brings (``pip install 'asrn[deep]'``)."""


def __getattr__(name: str) -> Any:
    module = _DEEP.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    try:
        value = getattr(importlib.import_module(module), name)
    except ModuleNotFoundError as err:
        missing = (err.name or "").partition(".")[0]
        if missing not in DEEP_MODULES:
            raise
        raise ModuleNotFoundError(
            f"asrn.learners.{name} needs the deep extra ({missing} is not installed): pip install 'asrn[deep]'",
            name=missing,
        ) from None
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_DEEP))


__all__ = [
    "EarlyFitWarning",
    "TabularConfig",
    "TabularQAgent",
    "TabularRun",
    "calibration_for",
    "optimal_q",
    "run_tabular",
    *_DEEP,
]
