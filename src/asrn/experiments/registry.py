"""Experiments a sweep can run, by name.

An experiment is data plus a function: a frozen parameters dataclass whose fields are typed
(``int``, ``float``, ``bool`` or ``str``) and have defaults, and ``run(params, seed)`` that returns
a flat ``dict`` of scalars (the row a sweep writes for one seed). ``seed`` is an ``int`` or a
:class:`numpy.random.SeedSequence`, the only source of the run's randomness.

Every experiment registers itself the same way: its module defines the parameters class and the
runner and calls :func:`register_experiment` when imported; this module names each module once
(:data:`EXPERIMENT_MODULES`, through :func:`register_lazy`) and imports it when the experiment is
first looked up by name. So listing or validating a bandit sweep never imports torch, and a
worker process that only knows a name finds the experiment.

The experiments:

- ``bandit`` (:mod:`asrn.experiments.bandit.sweep`): the paper's tabular Q-learner on the
  two-armed bandit (figs 2 and 5), many agents per seed, with or without ASRN;
- ``probe`` (:mod:`asrn.experiments.probe`): synthetic seeded draws that exercise a sweep's
  machinery (resume, failures, crashes, backends) in milliseconds: the one for trying sweeps out;
- ``consultant`` and ``drive``: the deep experiments, when the ``deep`` extra is installed;
- ``consultant-jax`` (:mod:`asrn.experiments.consultant_jax.sweep`): the consultant on the JAX engine (``jax``
  extra; seeds in ``[0, 2**32)``);
- ``suite-chunk`` (:mod:`asrn.experiments.suite.sweep`): one chunk of seeds of ``asrn suite``,
  the unit its ``--workers`` and ``--backend ray`` run (``jax`` extra).
"""

from __future__ import annotations

import importlib
import typing
from collections.abc import Callable
from dataclasses import MISSING, dataclass, fields
from typing import Any

import numpy as np

Scalar = int | float | bool | str
SCALAR_TYPES = (int, float, bool, str)
"""Types a parameter field or a result value may have: what TOML and a CSV cell both hold."""


@dataclass(frozen=True)
class Experiment:
    """A registered experiment: its parameters class, its runner and a one-line description."""

    name: str
    params_class: type
    run: Callable[[Any, int | np.random.SeedSequence], dict[str, Scalar]]
    description: str = ""
    success_metrics: tuple[tuple[str, str], ...] = ()
    """Pairs ``(count, trials)`` of result columns that hold a count of successes out of a number
    of trials (agents that prefer right, out of agents): reports pool them into Wilson intervals."""
    workdir: bool = False
    """Whether ``run`` takes a third argument, ``workdir``: the sweep's directory (on the machine
    that runs the unit), the only place where the unit may keep files of its own (checkpoints)."""
    worker_bytes: int | None = None
    """Memory one sweep worker process of this experiment takes before its unit allocates
    anything; ``None``: the sweep's figure for an experiment of its kind (light, or needing an
    extra such as torch; :func:`asrn.sweep.backends.worker_bytes`)."""
    seed_limit: int | None = None
    """Seeds the experiment takes are below this (the JAX engine's ``2**32``); ``None``: every seed
    of ``[0, 2**63)``. A sweep with ``seeding = "common"`` refuses others when its spec is read."""

    def param_types(self) -> dict[str, type]:
        """Field name -> scalar type, in declaration order."""
        return param_types(self.params_class)

    def defaults(self) -> dict[str, Scalar]:
        out = {}
        for f in fields(self.params_class):
            if f.default is MISSING:
                raise TypeError(f"experiment {self.name!r}: parameter {f.name!r} has no default")
            out[f.name] = f.default
        return out

    def make_params(self, values: dict[str, Any]) -> Any:
        """The parameters dataclass with ``values`` over the defaults (validated by the class)."""
        return self.params_class(**values)


def param_types(cls: type) -> dict[str, type]:
    hints = typing.get_type_hints(cls)
    out = {}
    for f in fields(cls):
        tp = hints[f.name]
        if tp not in SCALAR_TYPES:
            raise TypeError(f"{cls.__name__}.{f.name}: parameter type must be int, float, bool or str, got {tp}")
        out[f.name] = tp
    return out


_REGISTRY: dict[str, Experiment] = {}
_LAZY: dict[str, str] = {}
"""Name -> module that registers it when imported (heavy dependencies stay unimported)."""
_EXTRAS: dict[str, str | None] = {}
"""Name -> the extra its module needs (``None``: the core install)."""


def register_experiment(experiment: Experiment) -> Experiment:
    """Add ``experiment`` to the registry (a later entry of the same name replaces it)."""
    param_types(experiment.params_class)  # refuse untyped fields now, not at sweep time
    experiment.defaults()
    _REGISTRY[experiment.name] = experiment
    return experiment


def register_lazy(name: str, module: str, extra: str | None = "deep") -> None:
    """Declare that importing ``module`` registers the experiment ``name``; ``extra`` is the
    optional dependency group it needs (named in the error when its import fails)."""
    _LAZY[name] = module
    _EXTRAS[name] = extra


def experiment_names() -> list[str]:
    """Every experiment that can be looked up (registered, or named with its module)."""
    return sorted(set(_REGISTRY) | set(_LAZY))


def experiment_extra(name: str) -> str | None:
    """The optional dependency group the experiment ``name`` needs (``None``: the core install)."""
    return _EXTRAS.get(name)


def _install_hint(name: str) -> str:
    extra = _EXTRAS.get(name)
    return f"install the {extra!r} extra: pip install 'asrn[{extra}]'" if extra else "reinstall asrn"


def get_experiment(name: str) -> Experiment:
    """Look an experiment up by name, importing its module first when it is a lazy entry."""
    if name not in _REGISTRY and name in _LAZY:
        try:
            importlib.import_module(_LAZY[name])
        except ImportError as err:
            if _EXTRAS.get(name) is None:
                raise
            raise ValueError(
                f"experiment {name!r} needs a dependency that is not installed ({err}); {_install_hint(name)}"
            ) from err
    if name not in _REGISTRY and name in _LAZY:
        raise ValueError(f"experiment {name!r} is unavailable here: {_install_hint(name)}")
    if name not in _REGISTRY:
        raise ValueError(f"unknown experiment {name!r} (known: {', '.join(experiment_names())})")
    return _REGISTRY[name]


EXPERIMENT_MODULES: dict[str, tuple[str, str | None]] = {
    "bandit": ("asrn.experiments.bandit.sweep", None),
    "probe": ("asrn.experiments.probe", None),
    "karmed": ("asrn.experiments.studies.sweep", None),
    "consultant": ("asrn.experiments.consultant", "deep"),
    "drive": ("asrn.experiments.drive", "deep"),
    "consultant-jax": ("asrn.experiments.consultant_jax.sweep", "jax"),
    "suite-chunk": ("asrn.experiments.suite.sweep", "jax"),
}
"""Name -> (the module that registers it, the extra it needs): every experiment of the package."""

for _name, (_module, _extra) in EXPERIMENT_MODULES.items():
    register_lazy(_name, _module, _extra)

_MOVED = {
    "BanditParams": "asrn.experiments.bandit.sweep",
    "run_bandit": "asrn.experiments.bandit.sweep",
    "BANDIT_ENGINES": "asrn.experiments.bandit.sweep",
    "ProbeParams": "asrn.experiments.probe",
    "run_probe": "asrn.experiments.probe",
}
"""Names that lived here before the experiments got modules of their own, still importable."""


def __getattr__(name: str) -> Any:
    if name in _MOVED:
        return getattr(importlib.import_module(_MOVED[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
