"""One frozen config per bandit figure, and the two presets.

``reference`` (the default) has the values the authors' program ran, which made the published
images; ``paper`` has the values the paper's text states where it differs (fig 1's arms, learner
and smoothing, fig 2's right arm). Fig 3 plots the runs of fig 2; fig5-asrn is fig 5's grid with
ASRN on.

Every agent learns with the reference learner of :mod:`asrn.learners.tabular`; with ASRN on, it
owns an ASRN instance calibrated on its own first tenth of the pulls (K = T / 10, quantile
binning, 10 bins, frozen fit).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from asrn._validate import check_int, check_real
from asrn.envs.bandit import FIG2, BanditArms
from asrn.learners.tabular import TabularConfig
from asrn.scheme import ASRNConfig


def _asrn(pulls: int, n_bins: int) -> ASRNConfig:
    return ASRNConfig(calibration=FIG2.calibration(pulls), n_bins=n_bins)


@dataclass(frozen=True)
class CurveFigure:
    """Agents followed pull by pull, without and with ASRN (figs 1, 2 and 3)."""

    agents: int
    """Independent agents per run."""
    pulls: int
    """Pulls per agent (T); ASRN calibrates on the first T / 10."""
    arms: BanditArms
    """The two arms."""
    learner: TabularConfig
    """The tabular learner's hyper-parameters."""
    box: int
    """Width of the box filter the plot smooths with ('valid' mode)."""
    n_bins: int = FIG2.n_bins
    """ASRN bins (B)."""

    def __post_init__(self) -> None:
        check_int("agents", self.agents, minimum=1)
        check_int("pulls", self.pulls, minimum=10 * self.n_bins)
        check_int("box", self.box, minimum=1)
        check_int("n_bins", self.n_bins, minimum=1)

    @property
    def asrn(self) -> ASRNConfig:
        """Each agent's ASRN: K = a tenth of the pulls, ``n_bins`` quantile bins."""
        return _asrn(self.pulls, self.n_bins)

    @property
    def box_used(self) -> int:
        """The box width actually used: at most a fifth of the pulls, so a short run still plots."""
        return max(1, min(self.box, self.pulls // 5))


@dataclass(frozen=True)
class TrapFigure:
    """One agent without exploration, its two Q values pull by pull (fig 4)."""

    pulls: int = 400
    """Pulls of each candidate agent."""
    arms: BanditArms = BanditArms(0.0, 0.5, 1.0, 7.0)
    """The two arms."""
    learner: TabularConfig = TabularConfig(epsilon=0.0)
    """The learner: fig 2's, without exploration."""
    candidates: int = 1000
    """Agents run to find one that enters and leaves the trap (the figure shows one)."""

    def __post_init__(self) -> None:
        check_int("pulls", self.pulls, minimum=1)
        check_int("candidates", self.candidates, minimum=1)


@dataclass(frozen=True)
class GridFigure:
    """The heat map: agents preferring right after the last pull, per (sigma_left, sigma_right)
    cell (fig 5). ``sigma_left = i * left_step``, ``sigma_right = j * right_step``."""

    agents: int = 50
    """Agents per cell."""
    pulls: int = FIG2.pulls
    """Pulls per agent."""
    n_left: int = 50
    """Rows: values of sigma_left."""
    left_step: float = 0.2
    """Step between rows."""
    n_right: int = 50
    """Columns: values of sigma_right."""
    right_step: float = 0.4
    """Step between columns."""
    mu_left: float = FIG2.mu_left
    """Mean of the left arm."""
    mu_right: float = FIG2.mu_right
    """Mean of the right arm."""
    learner: TabularConfig = TabularConfig()
    """The tabular learner (fig 2's)."""
    n_bins: int = FIG2.n_bins
    """ASRN bins (B), for fig5-asrn."""

    def __post_init__(self) -> None:
        check_int("agents", self.agents, minimum=1)
        check_int("pulls", self.pulls, minimum=10 * self.n_bins)
        check_int("n_left", self.n_left, minimum=1)
        check_int("n_right", self.n_right, minimum=1)
        check_real("left_step", self.left_step, low=0.0, low_open=True)
        check_real("right_step", self.right_step, low=0.0, low_open=True)

    @property
    def sigma_left(self) -> np.ndarray:
        """The rows' sigma_left."""
        return np.round(np.arange(self.n_left) * self.left_step, 10)

    @property
    def sigma_right(self) -> np.ndarray:
        """The columns' sigma_right."""
        return np.round(np.arange(self.n_right) * self.right_step, 10)

    @property
    def asrn(self) -> ASRNConfig:
        """Each agent's ASRN in fig5-asrn: K = a tenth of the pulls."""
        return _asrn(self.pulls, self.n_bins)

    @property
    def agent_steps(self) -> int:
        """Pulls of all the agents of the grid together."""
        return self.n_left * self.n_right * self.agents * self.pulls

    def row(self, i: int) -> list[BanditArms]:
        """The cells of row ``i`` (one sigma_left), in sigma_right order."""
        sl = float(self.sigma_left[i])
        return [BanditArms(self.mu_left, sl, self.mu_right, float(sr)) for sr in self.sigma_right]


@dataclass(frozen=True)
class BanditPreset:
    """One config per figure. Fig 3 plots the runs of fig 2; fig5-asrn is fig 5 with ASRN on."""

    name: str
    """``reference`` or ``paper`` (or a name of your own)."""
    fig1: CurveFigure
    """Fig 1: every agent's reward."""
    fig2: CurveFigure
    """Figs 2 and 3: the fraction preferring right and the loss by preference."""
    fig4: TrapFigure = field(default_factory=TrapFigure)
    """Fig 4: one agent's Q values."""
    fig5: GridFigure = field(default_factory=GridFigure)
    """Fig 5 (and fig5-asrn): the heat map."""

    def scaled(self, agents: int | None = None, pulls: int | None = None, grid: int | None = None) -> BanditPreset:
        """The preset with ``agents`` in figs 1, 2, 3 and per cell of 5; ``pulls`` in every figure;
        a ``grid`` x ``grid`` fig-5 grid over the same sigma ranges."""
        p = self
        if agents is not None:
            agents = check_int("agents", agents, minimum=1)
            p = replace(p, fig1=replace(p.fig1, agents=agents), fig2=replace(p.fig2, agents=agents))
            p = replace(p, fig5=replace(p.fig5, agents=agents))
        if pulls is not None:
            pulls = check_int("pulls", pulls, minimum=100)
            p = replace(p, fig1=replace(p.fig1, pulls=pulls), fig2=replace(p.fig2, pulls=pulls))
            p = replace(p, fig4=replace(p.fig4, pulls=pulls), fig5=replace(p.fig5, pulls=pulls))
        if grid is not None:
            grid = check_int("grid", grid, minimum=2)
            g = p.fig5
            left, right = g.left_step * g.n_left / grid, g.right_step * g.n_right / grid
            p = replace(p, fig5=replace(g, n_left=grid, left_step=left, n_right=grid, right_step=right))
        return p

    def smoke(self) -> BanditPreset:
        """A seconds-long version of every figure, the same code path: 4 agents, 200 pulls, a 3 x 3 grid."""
        return self.scaled(agents=4, pulls=200, grid=3)

    def to_dict(self) -> dict[str, Any]:
        """The preset as plain data (for ``reproduce.json``)."""
        return asdict(self)


FIG2_ARMS = BanditArms(FIG2.mu_left, FIG2.sigma_left, FIG2.mu_right, FIG2.sigma_right)
"""Fig 2's arms: the broken-armed bandit."""
FIG2_LEARNER = TabularConfig(FIG2.alpha, FIG2.gamma, FIG2.epsilon, FIG2.epsilon_decay)
"""Fig 2's learner (the reference learner's defaults)."""

REFERENCE = BanditPreset(
    name="reference",
    fig1=CurveFigure(
        agents=10,
        pulls=2000,
        arms=BanditArms(0.0, 0.0, 1.0, 8.0),
        learner=TabularConfig(alpha=0.1, gamma=0.9, epsilon=1.0, epsilon_decay=0.99),
        box=300,
    ),
    fig2=CurveFigure(agents=FIG2.agents, pulls=FIG2.pulls, arms=FIG2_ARMS, learner=FIG2_LEARNER, box=FIG2.box),
)
"""The bandit figures as the reference program ran them: the values that made the published figures."""

PAPER = replace(
    REFERENCE,
    name="paper",
    fig1=CurveFigure(
        agents=10,
        pulls=2000,
        arms=BanditArms(0.0, 0.0, 1.0, 2.5),
        learner=TabularConfig(alpha=0.05, gamma=0.95, epsilon=1.0, epsilon_decay=0.999),
        box=50,
    ),
    fig2=replace(REFERENCE.fig2, arms=replace(FIG2_ARMS, sigma_right=2.5)),
)
"""The values the paper's text states where they differ from the reference program's; the rest as in
``reference``. The learner semantics (self bootstrap, quantile bins) stay the reference program's."""

PRESETS = {"reference": REFERENCE, "paper": PAPER}
"""The presets by name (``asrn reproduce --preset``)."""
