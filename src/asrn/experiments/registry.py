"""Experiments a sweep can run, by name.

An experiment is data plus a function: a frozen parameters dataclass whose fields are typed
(``int``, ``float``, ``bool`` or ``str``) and have defaults, and ``run(params, seed)`` that returns
a flat ``dict`` of scalars (the row a sweep writes for one seed). ``seed`` is an ``int`` or a
:class:`numpy.random.SeedSequence`, the only source of the run's randomness.

Entries for experiments with heavy dependencies (torch, Stable-Baselines3) name their module and
are imported only when the experiment is looked up, so that listing or validating a bandit sweep
never imports torch.

Registered here:

- ``bandit``: the paper's tabular Q-learner on the two-armed bandit (figs 2 and 5), many agents
  per seed, with or without ASRN;
- ``probe``: a synthetic experiment that draws a few numbers from its seed, optionally sleeps and
  optionally fails on chosen seeds; it exercises a sweep's machinery (resume, failures,
  backends) in milliseconds and is what the sweep tests run;
- ``consultant`` and ``drive``: the deep experiments, when their modules are installed.
"""

from __future__ import annotations

import importlib
import os
import time
import typing
from collections.abc import Callable
from dataclasses import MISSING, dataclass, fields
from typing import Any

import numpy as np

from asrn._validate import check_choice, check_int, check_real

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


def register_experiment(experiment: Experiment) -> Experiment:
    """Add ``experiment`` to the registry (a later entry of the same name replaces it)."""
    param_types(experiment.params_class)  # refuse untyped fields now, not at sweep time
    experiment.defaults()
    _REGISTRY[experiment.name] = experiment
    return experiment


def register_lazy(name: str, module: str) -> None:
    """Declare that importing ``module`` registers the experiment ``name``."""
    _LAZY[name] = module


def experiment_names() -> list[str]:
    return sorted(set(_REGISTRY) | set(_LAZY))


def get_experiment(name: str) -> Experiment:
    """Look an experiment up by name, importing its module first when it is a lazy entry."""
    if name not in _REGISTRY and name in _LAZY:
        try:
            importlib.import_module(_LAZY[name])
        except ImportError as err:
            raise ValueError(
                f"experiment {name!r} needs a dependency that is not installed ({err}); "
                "install the 'deep' extra: pip install 'asrn[deep]'"
            ) from err
    if name not in _REGISTRY and name in _LAZY:
        raise ValueError(f"experiment {name!r} is unavailable here: install the 'deep' extra: pip install 'asrn[deep]'")
    if name not in _REGISTRY:
        raise ValueError(f"unknown experiment {name!r} (known: {', '.join(experiment_names())})")
    return _REGISTRY[name]


# --------------------------------------------------------------------------------------------
# bandit
# --------------------------------------------------------------------------------------------


BANDIT_ENGINES = ("fast", "numpy")


@dataclass(frozen=True)
class BanditParams:
    """One bandit run: ``agents`` independent tabular Q-learners, ``pulls`` pulls each.

    Defaults: fig 2 of the reference program (SPEC section 3), without ASRN.
    """

    mu_left: float = 0.0
    """Mean of the left ("boring") arm."""
    sigma_left: float = 0.0
    """Standard deviation of the left arm (0: the broken-armed bandit)."""
    mu_right: float = 1.0
    """Mean of the right ("interesting") arm."""
    sigma_right: float = 10.0
    """Standard deviation of the right arm."""
    alpha: float = 0.1
    gamma: float = 0.9
    epsilon: float = 1.0
    epsilon_decay: float = 0.999
    bootstrap: str = "self"
    """``"self"`` (reference program) or ``"max"`` (paper eq. 5)."""
    init: str = "optimal"
    init_scale: float = 1.0
    agents: int = 50
    pulls: int = 10000
    asrn: bool = False
    """Give every agent its own ASRN instance (paper eqs. 1-4)."""
    calibration: int = 0
    """K; 0 means a tenth of the pulls, as the reference program does."""
    n_bins: int = 10
    binning: str = "quantile"
    wait: int = 0
    engine: str = "fast"
    """``"fast"``: the compiled simulator :func:`asrn.learners.fast.simulate` (tens of times
    faster; its own random streams); ``"numpy"``: :func:`asrn.learners.tabular.run_tabular`, the
    reference implementation. The two agree in distribution, not draw for draw."""

    def __post_init__(self) -> None:
        from asrn.envs.bandit import BanditArms

        BanditArms(self.mu_left, self.sigma_left, self.mu_right, self.sigma_right)
        self.tabular_config()
        check_int("agents", self.agents, minimum=1)
        check_int("pulls", self.pulls, minimum=1)
        check_int("calibration", self.calibration, minimum=0)
        check_choice("engine", self.engine, BANDIT_ENGINES)
        if self.asrn:
            self.asrn_config()

    def tabular_config(self):
        from asrn.learners.tabular import TabularConfig

        return TabularConfig(
            self.alpha, self.gamma, self.epsilon, self.epsilon_decay, self.bootstrap, self.init, self.init_scale
        )

    @property
    def k(self) -> int:
        return self.calibration if self.calibration > 0 else self.pulls // 10

    def asrn_config(self):
        from asrn.scheme import ASRNConfig

        if self.k < self.n_bins:
            raise ValueError(
                f"calibration must be >= n_bins ({self.n_bins}) with asrn on, got {self.k}"
                + (" (a tenth of pulls)" if self.calibration == 0 else "")
            )
        return ASRNConfig(calibration=self.k, n_bins=self.n_bins, binning=self.binning, wait=self.wait)


def run_bandit(params: BanditParams, seed: int | np.random.SeedSequence) -> dict[str, Scalar]:
    """Run the agents; report their end state (fig 5's cell value is ``n_right`` of 50 agents).

    ``fraction_right_last``: the greedy preference for the right arm averaged over agents and
    over the last tenth of the pulls (fig 2's curve at its end).
    """
    from asrn.envs.bandit import BanditArms

    arms = BanditArms(params.mu_left, params.sigma_left, params.mu_right, params.sigma_right)
    config = params.tabular_config()
    asrn = params.asrn_config() if params.asrn else None
    tail = max(1, params.pulls // 10)
    if params.engine == "fast":
        from asrn.learners.fast import simulate

        run = simulate(config, arms, params.agents, params.pulls, seed=seed, asrn=asrn, record="summary")
        q_final = run.q_final
        last = float(run.n_right[-tail:].sum() / (tail * params.agents))
    else:
        from asrn.learners.tabular import run_tabular

        run = run_tabular(config, arms, params.agents, params.pulls, seed=seed, asrn=asrn, record=("prefers_right",))
        q_final = run.q_final
        last = float(run.prefers_right[-tail:].mean())
    right = q_final[:, 1] > q_final[:, 0]
    return {
        "n_agents": params.agents,
        "n_right": int(right.sum()),
        "fraction_right": float(right.mean()),
        "fraction_right_last": last,
        "q_left_mean": float(q_final[:, 0].mean()),
        "q_right_mean": float(q_final[:, 1].mean()),
    }


register_experiment(
    Experiment(
        name="bandit",
        params_class=BanditParams,
        run=run_bandit,
        description="tabular Q-learners on the two-armed bandit, with or without ASRN (figs 2, 5)",
        success_metrics=(("n_right", "n_agents"),),
    )
)


# --------------------------------------------------------------------------------------------
# probe
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ProbeParams:
    """A synthetic unit of work for exercising sweeps."""

    loc: float = 0.0
    """Mean of the drawn numbers."""
    scale: float = 1.0
    """Standard deviation of the drawn numbers."""
    draws: int = 10
    """How many numbers to draw."""
    sleep: float = 0.0
    """Seconds to sleep before returning (to make a unit slow)."""
    fail_seed: int = -1
    """Raise ``RuntimeError`` when the unit's seed equals this (-1: never)."""
    crash_seed: int = -1
    """End the worker process abruptly (``os._exit``) when the unit's seed equals this (-1: never),
    as a crash in native code or the out-of-memory killer would."""
    label: str = ""

    def __post_init__(self) -> None:
        check_real("loc", self.loc)
        check_real("scale", self.scale, low=0.0)
        check_int("draws", self.draws, minimum=1)
        check_real("sleep", self.sleep, low=0.0, high=3600.0)
        check_int("fail_seed", self.fail_seed, minimum=-1)
        check_int("crash_seed", self.crash_seed, minimum=-1)


def run_probe(params: ProbeParams, seed: int | np.random.SeedSequence) -> dict[str, Scalar]:
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    if params.fail_seed >= 0 and ss.entropy == params.fail_seed:
        raise RuntimeError(f"probe asked to fail on seed {params.fail_seed}")
    if params.crash_seed >= 0 and ss.entropy == params.crash_seed:
        os._exit(70)
    if params.sleep > 0:
        time.sleep(params.sleep)
    x = params.loc + params.scale * np.random.default_rng(ss).standard_normal(params.draws)
    return {"mean": float(x.mean()), "first": float(x[0]), "positive": bool(x[0] > 0), "n": params.draws}


register_experiment(
    Experiment(
        name="probe",
        params_class=ProbeParams,
        run=run_probe,
        description="synthetic seeded draws, optional sleep and failure: exercises the sweep machinery",
    )
)

register_lazy("consultant", "asrn.experiments.consultant")
register_lazy("drive", "asrn.experiments.registry_deep")
