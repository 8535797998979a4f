"""Learners that use ASRN: the tabular Q-learner, and Stable-Baselines3's deep learners with ASRN.

The deep learners need the ``deep`` extra (torch, stable-baselines3) and are imported lazily: importing
:mod:`asrn.learners` does not import torch until one of ``ASRNDQN``, ``ASRNPPO``, ``ASRNA2C``,
``ASRNSAC``, ``ASRNTD3`` is used.
"""

from __future__ import annotations

import importlib
from typing import Any

from asrn.learners.tabular import TabularConfig, TabularQAgent, TabularRun, optimal_q, run_tabular

_DEEP = {
    "ASRNDQN": "asrn.learners.dqn",
    "ASRNPPO": "asrn.learners.onpolicy",
    "ASRNA2C": "asrn.learners.onpolicy",
    "ASRNSAC": "asrn.learners.sac",
    "ASRNTD3": "asrn.learners.td3",
    "TDBatch": "asrn.learners._sb3",
}


def __getattr__(name: str) -> Any:
    module = _DEEP.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_DEEP))


__all__ = ["TabularConfig", "TabularQAgent", "TabularRun", "optimal_q", "run_tabular", *_DEEP]
