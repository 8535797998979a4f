"""The JAX engine: ASRN, the deep bandit and the agents as pure functions, many seeds in one program.

Everything here is a pure function of arrays and an explicit ``jax.random`` key, so a whole
training run compiles under one ``jit`` and maps with ``vmap`` over seeds and over the numbers of
a condition. The modules:

- :mod:`asrn.jax.seeding`: one key per integer seed, split into the env, agent and noise streams;
- :mod:`asrn.jax.scheme`: the scheme of :mod:`asrn.scheme` as immutable state and
  pure functions, with the conditions (none, asrn, uniform-matched, uniform) as data;
- :mod:`asrn.jax.envs`: the deep broken-armed bandit with gymnax's interface;
- :mod:`asrn.jax.wrappers`: reward wrappers for any gymnax-interface environment (bsuite's noise
  and scale);
- :mod:`asrn.jax.dqn` and :mod:`asrn.jax.ppo`: the agents, a whole training run per call, on any
  gymnax-interface environment with discrete actions;
- :mod:`asrn.jax.evaluate`: the return of the trained policies (and of a random one);
- :mod:`asrn.jax.runner`: a resumable runner of batches of runs (chunks of seeds times
  conditions, written atomically, with the digests of their settings and code).

The engine imports nothing of the experiments built on it (:mod:`asrn.experiments.consultant_jax`,
:mod:`asrn.experiments.dose_response`, the suite).

Needs the ``jax`` extra (``pip install 'asrn[jax]'``); ``import asrn`` never imports it.
"""

from __future__ import annotations

import importlib.util as _util
import sys as _sys

EXTRA = ("jax", "flax", "optax", "gymnax")
"""The modules of the ``jax`` extra: the engine refuses to import without any of them, naming it."""


def _missing(names: tuple[str, ...]) -> list[str]:
    out = []
    for name in names:
        if name in _sys.modules and _sys.modules[name] is None:  # blocked, as an import of it would be
            out.append(name)
            continue
        try:
            found = _util.find_spec(name) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            out.append(name)
    return out


_absent = _missing(EXTRA)
if _absent:
    raise ModuleNotFoundError(
        f"asrn.jax needs {', '.join(_absent)} (the jax extra): pip install 'asrn[jax]' (jax, flax, optax, gymnax)",
        name=_absent[0],
    )
