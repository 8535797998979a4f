"""The two-armed Gaussian bandit of the paper, as a Gymnasium env and in vectorised form.

The k-armed generalisation, with arms that switch or drift, is :mod:`asrn.envs.karmed`. The
bandit's reference settings, fig 2 of the paper as the reference program ran it (:data:`FIG2`),
live here too: the env's and the tabular learner's defaults, and what the experiments read.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from asrn._validate import check_int, check_real
from asrn.envs.karmed import VectorKArmedBandit, check_arm

LEFT, RIGHT = 0, 1
"""Arm indices: left is the "boring" arm, right the "interesting" one."""


@dataclass(frozen=True)
class Fig2Parameters:
    """The numbers of fig 2 (reference program), as plain scalars: the bandit's reference settings.

    As the reference program ran fig 2: arms ``Normal(0, 0)`` (left, "boring") and ``Normal(1, 10^2)`` (right,
    "interesting"); the reference learner with ``alpha = 0.1``, ``gamma = 0.9``, ``epsilon = 1``
    decayed by ``0.999`` before every pull; 100 agents x 10000 pulls; ASRN calibrated on each
    agent's first tenth of the pulls with 10 bins; the plot smoothed by a box filter of 300 pulls.

    The defaults of :class:`BanditArms` and :class:`asrn.learners.tabular.TabularConfig`, the
    figure presets (:mod:`asrn.experiments.bandit.config`), the demo and the sweep entry
    ``bandit`` all read these numbers from :data:`FIG2`.
    """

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
"""Fig 2's parameters, defined once: the one instance every caller reads."""


@dataclass(frozen=True)
class BanditArms:
    """Means and standard deviations of the two arms: arm ``a`` pays ``Normal(mu_a, sigma_a^2)``.

    ``sigma_left = 0`` makes the broken-armed bandit. The defaults are fig 2's arms (:data:`FIG2`).
    """

    mu_left: float = FIG2.mu_left
    sigma_left: float = FIG2.sigma_left
    mu_right: float = FIG2.mu_right
    sigma_right: float = FIG2.sigma_right

    def __post_init__(self) -> None:
        for name in ("mu_left", "mu_right"):
            check_real(name, getattr(self, name))
        for name in ("sigma_left", "sigma_right"):
            check_real(name, getattr(self, name), low=0.0)
        check_arm("mu_left", self.mu_left, "sigma_left", self.sigma_left)
        check_arm("mu_right", self.mu_right, "sigma_right", self.sigma_right)

    @property
    def mu(self) -> np.ndarray:
        return np.array([self.mu_left, self.mu_right])

    @property
    def sigma(self) -> np.ndarray:
        return np.array([self.sigma_left, self.sigma_right])


class TwoArmedBanditEnv(gym.Env[np.int64, np.int64]):
    """A single-state bandit with a boring and an interesting arm.

    ## Action Space
    ``Discrete(2)``: 0 pulls the left ("boring") arm, 1 the right ("interesting") one.

    ## Observation Space
    ``Discrete(1)``: there is one state, always observed as 0.

    ## Rewards
    Pulling arm ``a`` pays a draw of ``Normal(mu_a, sigma_a^2)`` from the env's own generator.

    ## Episode End
    The bandit never terminates; the episode is truncated after ``max_pulls`` pulls when that is
    set (default: never).

    ## Arguments
    ``mu_left, sigma_left, mu_right, sigma_right`` (see :class:`BanditArms`) and ``max_pulls``.
    Registered as ``asrn/TwoArmedBandit-v0`` (``sigma_left=0.5, sigma_right=7``, fig 4's arms) and
    ``asrn/BrokenArmedBandit-v0`` (``sigma_left=0, sigma_right=10``, fig 2's arms).
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        mu_left: float = 0.0,
        sigma_left: float = 0.0,
        mu_right: float = 1.0,
        sigma_right: float = 10.0,
        max_pulls: int | None = None,
    ):
        self.arms = BanditArms(mu_left, sigma_left, mu_right, sigma_right)
        self.max_pulls = None if max_pulls is None else check_int("max_pulls", max_pulls, minimum=1)
        self.action_space = gym.spaces.Discrete(2)
        self.observation_space = gym.spaces.Discrete(1)
        self._mu = self.arms.mu
        self._sigma = self.arms.sigma
        self._pulls = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._pulls = 0
        return np.int64(0), {}

    def step(self, action: Any):
        if not self.action_space.contains(action):
            raise ValueError(f"action must be 0 (left) or 1 (right), got {action!r}")
        a = int(action)
        reward = float(self._mu[a] + self._sigma[a] * self.np_random.standard_normal())
        self._pulls += 1
        truncated = self.max_pulls is not None and self._pulls >= self.max_pulls
        return np.int64(0), reward, False, truncated, {"arm_mean": float(self._mu[a])}


class VectorBandit(VectorKArmedBandit):
    """Many independent copies of the bandit, one per agent, stepped together.

    ``pull(actions)`` returns one reward per agent, drawn from this object's own generator. With
    one agent it draws exactly what :class:`TwoArmedBanditEnv` draws for the same generator.
    ``arms`` may also be a :class:`asrn.envs.karmed.KArms` (k arms, switches, drift): this is
    :class:`asrn.envs.karmed.VectorKArmedBandit` under its two-armed name.
    """
