"""The JAX engine's command line moved to :mod:`asrn.experiments.consultant_jax.cli` (and
:mod:`asrn.experiments.dose_response.cli`); its names stay importable from here, each warning once
(:mod:`asrn._moved`). The engine itself imports nothing of the experiments."""

from __future__ import annotations

from asrn._moved import moved_names

_MOVED = {"main": "asrn.experiments.consultant_jax.cli", "cpu_flags": "asrn.experiments.consultant_jax.cli"}
"""Name -> the module it lives in now."""

_warned: set[str] = set()
__getattr__ = moved_names(__name__, _MOVED)


def __dir__() -> list[str]:
    return sorted(_MOVED)
