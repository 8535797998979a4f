"""The two-armed Gaussian bandit of the paper, as a Gymnasium env and in vectorised form.

The k-armed generalisation, with arms that switch or drift, is :mod:`asrn.envs.karmed`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from asrn._validate import check_int, check_real
from asrn.envs.karmed import VectorKArmedBandit
from asrn.experiments.bandit.fig2 import FIG2

LEFT, RIGHT = 0, 1
"""Arm indices: left is the "boring" arm, right the "interesting" one."""


@dataclass(frozen=True)
class BanditArms:
    """Means and standard deviations of the two arms: arm ``a`` pays ``Normal(mu_a, sigma_a^2)``.

    ``sigma_left = 0`` makes the broken-armed bandit. The defaults are fig 2's arms
    (:data:`asrn.experiments.bandit.fig2.FIG2`, a leaf module).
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
