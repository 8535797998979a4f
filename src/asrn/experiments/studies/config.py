"""What each study runs: its settings, the strategies it compares and their defaults.

Every study plays the fig 2 reference learner (:class:`asrn.learners.tabular.TabularConfig`'s
defaults: alpha 0.1, gamma 0.9, epsilon 1 decayed by 0.999 per pull, self bootstrap, optimal
start). A *run* is one setting (a row of the study) under one strategy: ASRN off (refit
``"none"``), or ASRN with a refit strategy. The strategies of one setting share their seed, so
they are the same agents on the same draws until ASRN first noises a reward.

- ``many-boring``: one interesting arm (mu 1, sigma 10) after ``m`` boring arms (mu 0, sigma
  ``linspace(0, 0.5, m)``), m = 1, 3, 9 (m = 1 is fig 2's bandit); T = 10000, K = T / 10.
- ``long-games``: fig 2's bandit for T = 1e4, 1e5, 1e6 pulls: ASRN with K = T / 10 (the reference
  rule), with a fixed K = 1000 frozen, and with the fixed K refit periodically, P = T / 10 (where
  P > K + 1, so not at T = 1e4, where P would equal K).
- ``changing``: fig 2's bandit whose two arms swap variances at T / 2 (``swap``), or whose means
  drift (``drift``, a random-walk step of 0.01 per pull); T = 10000, K = T / 10; frozen, window
  (the last K pairs, refit every K / 2 rewards) and periodic (P = T / 5: P = T / 10 would equal K).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from asrn.envs.karmed import DRIFT_STEP, KArms, Switch
from asrn.learners.tabular import TabularConfig
from asrn.scheme import ASRNConfig

STUDIES = ("many-boring", "long-games", "changing")
LEARNER = TabularConfig()
"""The fig 2 reference learner."""
INTERESTING = (1.0, 10.0)
"""``(mu, sigma)`` of the interesting arm: fig 2's right arm."""
CURVE_POINTS = 1000
"""Bins of each per-pull curve (the simulator sums ``T / CURVE_POINTS`` pulls per bin)."""
SMOKE_SCALE = 10
"""``--smoke`` divides every number of pulls (and K, P) by this, and runs 50 agents."""


@dataclass(frozen=True)
class Strategy:
    """ASRN off (``asrn=None``) or on with one refit strategy; ``label`` names it in figures."""

    label: str
    asrn: ASRNConfig | None = None

    @property
    def refit(self) -> str:
        return "none" if self.asrn is None else self.asrn.refit


@dataclass(frozen=True)
class Run:
    """One setting of a study under one strategy."""

    study: str
    settings: dict[str, Any]
    """The settings that vary in the study (``boring_arms``; ``pulls`` and ``calibration``; ``scenario``)."""
    strategy: Strategy
    arms: KArms
    pulls: int
    seed_key: tuple[int, ...]
    """Spawn key of the run's seed: the same for every strategy of one setting."""
    notes: dict[str, Any] = field(default_factory=dict)

    @property
    def stride(self) -> int:
        return max(1, self.pulls // CURVE_POINTS)


def boring_arms(m: int) -> KArms:
    """``m`` boring arms (mu 0, sigma ``linspace(0, 0.5, m)``), then the interesting one."""
    sigma = tuple(float(s) for s in np.linspace(0.0, 0.5, m)) + (INTERESTING[1],)
    return KArms(mu=(0.0,) * m + (INTERESTING[0],), sigma=sigma)


FIG2_ARMS = boring_arms(1)


def _frozen(k: int) -> Strategy:
    return Strategy(f"frozen K={k}", ASRNConfig(calibration=k))


def many_boring(scale: int = 1) -> list[Run]:
    pulls = 10000 // scale
    k = pulls // 10
    runs = []
    for i, m in enumerate((1, 3, 9)):
        for strategy in (Strategy("no ASRN"), _frozen(k)):
            runs.append(Run("many-boring", {"boring_arms": m}, strategy, boring_arms(m), pulls, (0, i)))
    return runs


def long_games(scale: int = 1) -> list[Run]:
    fixed = 1000 // scale
    runs = []
    for i, pulls in enumerate(n // scale for n in (10**4, 10**5, 10**6)):
        strategies = [Strategy("no ASRN"), _frozen(pulls // 10)]
        if fixed != pulls // 10:
            strategies.append(_frozen(fixed))
        period = pulls // 10
        if period > fixed + 1:
            strategies.append(
                Strategy(f"periodic K={fixed}", ASRNConfig(calibration=fixed, refit="periodic", period=period))
            )
        for strategy in strategies:
            k = None if strategy.asrn is None else strategy.asrn.calibration
            runs.append(Run("long-games", {"pulls": pulls, "calibration": k}, strategy, FIG2_ARMS, pulls, (1, i)))
    return runs


def changing_arms(scenario: str, pulls: int) -> KArms:
    """``swap``: the two arms exchange their sigmas at ``pulls // 2``; ``drift``: random-walk means."""
    mu, sigma = FIG2_ARMS.mu, FIG2_ARMS.sigma
    if scenario == "swap":
        return KArms(mu, sigma, switches=(Switch(pulls // 2, mu, sigma[::-1]),))
    return KArms(mu, sigma, drift=DRIFT_STEP)


def changing(scale: int = 1) -> list[Run]:
    pulls = 10000 // scale
    k = pulls // 10
    strategies = [
        Strategy("no ASRN"),
        _frozen(k),
        Strategy(f"window {k}, refit every {k // 2}", ASRNConfig(calibration=k, refit="window", refit_interval=k // 2)),
        Strategy(f"periodic P={pulls // 5}", ASRNConfig(calibration=k, refit="periodic", period=pulls // 5)),
    ]
    runs = []
    for i, scenario in enumerate(("swap", "drift")):
        arms = changing_arms(scenario, pulls)
        for strategy in strategies:
            runs.append(Run("changing", {"scenario": scenario}, strategy, arms, pulls, (2, i)))
    return runs


BUILDERS = {"many-boring": many_boring, "long-games": long_games, "changing": changing}


def study_runs(study: str, smoke: bool = False) -> list[Run]:
    """The runs of ``study`` (all of them at ``smoke`` scale with ``smoke``)."""
    if study not in BUILDERS:
        raise ValueError(f"unknown study {study!r} (known: {', '.join(STUDIES)})")
    return BUILDERS[study](SMOKE_SCALE if smoke else 1)
