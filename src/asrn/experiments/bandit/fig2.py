"""Fig 2's parameters, defined once: the broken-armed bandit as the reference program ran it.

SPEC section 3: arms ``Normal(0, 0)`` (left, "boring") and ``Normal(1, 10^2)`` (right,
"interesting"); the reference learner with ``alpha = 0.1``, ``gamma = 0.9``, ``epsilon = 1``
decayed by ``0.999`` before every pull; 100 agents x 10000 pulls; ASRN calibrated on each agent's
first tenth of the pulls with 10 bins; the plot smoothed by a box filter of 300 pulls.

The figure presets (:mod:`asrn.experiments.bandit.config`), the demo, the sweep entry
``bandit`` and the defaults of :class:`asrn.learners.tabular.TabularConfig` all read these
numbers from here. The module is a leaf: it imports nothing of the package, so a learner can take
its defaults from it without an import cycle.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Fig2Parameters:
    """The numbers of fig 2 (reference program), as plain scalars."""

    mu_left: float = 0.0
    """Mean of the left ("boring") arm."""
    sigma_left: float = 0.0
    """Standard deviation of the left arm: 0, the broken arm."""
    mu_right: float = 1.0
    """Mean of the right ("interesting") arm."""
    sigma_right: float = 10.0
    """Standard deviation of the right arm."""
    alpha: float = 0.1
    """Learning rate of the tabular learner."""
    gamma: float = 0.9
    """Discount of the tabular learner."""
    epsilon: float = 1.0
    """Initial exploration rate."""
    epsilon_decay: float = 0.999
    """Factor applied to epsilon before every pull."""
    agents: int = 100
    """Independent agents."""
    pulls: int = 10000
    """Pulls per agent (T)."""
    calibration_share: int = 10
    """ASRN calibrates on the first ``T // calibration_share`` rewards of each agent (K = T / 10)."""
    n_bins: int = 10
    """ASRN bins (B)."""
    box: int = 300
    """Width of the box filter the plot smooths with."""

    def calibration(self, pulls: int) -> int:
        """K for a run of ``pulls`` pulls: a tenth of them, as the reference program does."""
        return pulls // self.calibration_share


FIG2 = Fig2Parameters()
"""The one instance every caller reads."""
