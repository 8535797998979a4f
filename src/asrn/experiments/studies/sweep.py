"""The sweep entry ``karmed``: the studies' k-armed bandit as a unit of a sweep, for larger grids.

One unit is ``agents`` fig 2 reference learners on ``boring_arms`` boring arms (mu 0, sigma
``linspace(0, boring_sigma_max, m)``) and one interesting arm (``mu``, ``sigma``), fixed
(``scenario="fixed"``), swapping the arms' variances at half the pulls (``"swap"``, two arms
only) or with drifting means (``"drift"``), with or without ASRN under a refit strategy.
Importing the module registers the experiment; the registry imports it when ``karmed`` is looked up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from asrn._validate import check_choice, check_int, check_real
from asrn.envs.karmed import DRIFT_STEP, KArms, Switch
from asrn.experiments.registry import Experiment, Scalar, register_experiment
from asrn.experiments.studies.config import LEARNER
from asrn.scheme import REFITS, ASRNConfig

SCENARIOS = ("fixed", "swap", "drift")


@dataclass(frozen=True)
class KArmedParams:
    """One k-armed run. Defaults: fig 2's bandit (one boring arm), T = 10000, ASRN off."""

    boring_arms: int = 1
    """m: boring arms (mu 0) before the interesting one."""
    boring_sigma_max: float = 0.5
    """The boring arms' sigmas are ``linspace(0, boring_sigma_max, m)``."""
    mu: float = 1.0
    """Mean of the interesting arm."""
    sigma: float = 10.0
    """Standard deviation of the interesting arm."""
    scenario: str = "fixed"
    """``"fixed"``, ``"swap"`` (two arms exchange sigmas at half the pulls) or ``"drift"``."""
    agents: int = 1000
    pulls: int = 10000
    asrn: bool = False
    calibration: int = 0
    """K; 0 means a tenth of the pulls."""
    refit: str = "frozen"
    """``"frozen"``, ``"window"`` or ``"periodic"`` (with ASRN on)."""
    period: int = 0
    """P of the periodic refit; 0 means a tenth of the pulls."""
    refit_interval: int = 0
    """Rewards between window refits; 0 means half of K (the window is K pairs)."""

    def __post_init__(self) -> None:
        check_int("boring_arms", self.boring_arms, minimum=1)
        check_real("boring_sigma_max", self.boring_sigma_max, low=0.0)
        check_choice("scenario", self.scenario, SCENARIOS)
        if self.scenario == "swap" and self.boring_arms != 1:
            raise ValueError("scenario 'swap' exchanges the sigmas of two arms: it needs boring_arms = 1")
        check_int("agents", self.agents, minimum=1)
        check_int("pulls", self.pulls, minimum=2)
        check_choice("refit", self.refit, REFITS)
        self.arms()
        if self.asrn:
            self.asrn_config()

    def arms(self) -> KArms:
        m = self.boring_arms
        mu = (0.0,) * m + (self.mu,)
        sigma = tuple(float(s) for s in np.linspace(0.0, self.boring_sigma_max, m)) + (self.sigma,)
        if self.scenario == "swap":
            return KArms(mu, sigma, switches=(Switch(self.pulls // 2, mu, sigma[::-1]),))
        return KArms(mu, sigma, drift=DRIFT_STEP if self.scenario == "drift" else 0.0)

    def asrn_config(self) -> ASRNConfig:
        k = self.calibration or self.pulls // 10
        extra: dict = {}
        if self.refit == "periodic":
            extra["period"] = self.period or self.pulls // 10
        elif self.refit == "window":
            extra["refit_interval"] = self.refit_interval or max(1, k // 2)
        return ASRNConfig(calibration=k, refit=self.refit, **extra)


def run_karmed(params: KArmedParams, seed: int | np.random.SeedSequence) -> dict[str, Scalar]:
    """The agents' end state: how many prefer the best arm after the last pull, and the regret."""
    from asrn.learners.fast import simulate

    asrn = params.asrn_config() if params.asrn else None
    run = simulate(
        LEARNER, params.arms(), params.agents, params.pulls, seed=seed, asrn=asrn, record="summary",
        stride=max(1, params.pulls // 1000), track_best=True,
    )  # fmt: skip
    n_best = int(run.final_on_best.sum())
    return {
        "n_agents": params.agents,
        "n_best": n_best,
        "fraction_best": n_best / params.agents,
        "mean_regret": float(run.regret_sum.sum() / (params.agents * params.pulls)),
    }


EXPERIMENT = register_experiment(
    Experiment(
        name="karmed",
        params_class=KArmedParams,
        run=run_karmed,
        description="tabular Q-learners on k-armed bandits, fixed or changing, ASRN with a refit strategy",
        success_metrics=(("n_best", "n_agents"),),
    )
)
"""The registered experiment."""
