"""The sweep entry ``bandit``: the paper's tabular Q-learner on the two-armed bandit, many agents
per seed, with or without ASRN (one cell of fig 5, or fig 2's run, per unit of a sweep).

Importing the module registers the experiment (:func:`asrn.experiments.registry.register_experiment`);
the registry imports it when the name ``bandit`` is looked up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from asrn._validate import check_choice, check_int
from asrn.envs.bandit import FIG2, BanditArms
from asrn.experiments.registry import Experiment, Scalar, register_experiment
from asrn.learners.tabular import TabularConfig, run_tabular
from asrn.scheme import ASRNConfig

BANDIT_ENGINES = ("fast", "numpy")
"""The simulators a unit may run on."""


@dataclass(frozen=True)
class BanditParams:
    """One bandit run: ``agents`` independent tabular Q-learners, ``pulls`` pulls each.

    Defaults: fig 2 of the reference program (:data:`asrn.envs.bandit.FIG2`),
    without ASRN, with fig 5's 50 agents.
    """

    mu_left: float = FIG2.mu_left
    """Mean of the left ("boring") arm."""
    sigma_left: float = FIG2.sigma_left
    """Standard deviation of the left arm (0: the broken-armed bandit)."""
    mu_right: float = FIG2.mu_right
    """Mean of the right ("interesting") arm."""
    sigma_right: float = FIG2.sigma_right
    """Standard deviation of the right arm."""
    alpha: float = FIG2.alpha
    """Learning rate."""
    gamma: float = FIG2.gamma
    """Discount."""
    epsilon: float = FIG2.epsilon
    """Initial exploration rate."""
    epsilon_decay: float = FIG2.epsilon_decay
    """Factor applied to epsilon before every pull."""
    bootstrap: str = "self"
    """``"self"`` (reference program) or ``"max"`` (paper eq. 5)."""
    init: str = "optimal"
    """Initial Q: ``"optimal"``, ``"zeros"`` or ``"random"``."""
    init_scale: float = 1.0
    """Standard deviation of the ``"random"`` initialisation."""
    agents: int = 50
    """Independent agents (fig 5's per cell)."""
    pulls: int = FIG2.pulls
    """Pulls per agent."""
    asrn: bool = False
    """Give every agent its own ASRN instance (paper eqs. 1-4)."""
    calibration: int = 0
    """K; 0 means a tenth of the pulls, as the reference program does."""
    n_bins: int = FIG2.n_bins
    """ASRN bins (B)."""
    binning: str = "quantile"
    """``"quantile"`` (reference program) or ``"uniform"``."""
    wait: int = 0
    """Rewards passed unchanged and unrecorded before calibration."""
    engine: str = "fast"
    """``"fast"``: the compiled simulator :func:`asrn.learners.fast.simulate` (tens of times
    faster; its own random streams); ``"numpy"``: :func:`asrn.learners.tabular.run_tabular`, the
    reference implementation. The two agree in distribution, not draw for draw."""

    def __post_init__(self) -> None:
        BanditArms(self.mu_left, self.sigma_left, self.mu_right, self.sigma_right)
        self.tabular_config()
        check_int("agents", self.agents, minimum=1)
        check_int("pulls", self.pulls, minimum=1)
        check_int("calibration", self.calibration, minimum=0)
        check_choice("engine", self.engine, BANDIT_ENGINES)
        if self.asrn:
            self.asrn_config()

    def tabular_config(self) -> TabularConfig:
        """The learner's config."""
        return TabularConfig(
            self.alpha, self.gamma, self.epsilon, self.epsilon_decay, self.bootstrap, self.init, self.init_scale
        )

    @property
    def k(self) -> int:
        """The calibration length used (K)."""
        return self.calibration if self.calibration > 0 else FIG2.calibration(self.pulls)

    def asrn_config(self) -> ASRNConfig:
        """Each agent's ASRN config (refused when K < n_bins)."""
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


EXPERIMENT = register_experiment(
    Experiment(
        name="bandit",
        params_class=BanditParams,
        run=run_bandit,
        description="tabular Q-learners on the two-armed bandit, with or without ASRN (figs 2, 5)",
        success_metrics=(("n_right", "n_agents"),),
    )
)
"""The registered experiment."""
