"""A broken-armed bandit for function approximation: the test bed of the manipulative consultant.

The tabular bandit has one state, so a Q-table learns it exactly. Here every step shows a fresh
random feature vector that says nothing about the rewards, so a Q-network has to *generalise*
the choice over observations it has never seen, as a deep learner in a real task does.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from asrn._validate import check_int, check_real

BORING = 0
INTERESTING = 1


class DeepBanditEnv(gym.Env):
    """Broken-armed bandit with varying observations.

    ## Description

    Two choices in every step: a *boring* one that always pays the same low reward and an
    *interesting* one with a higher mean and a large variance (paper section 2: boring areas
    are the low-variance ones). A DQN that learns it sees low TD errors on the boring choice and
    high ones on the interesting choice, the situation of the paper's manipulative consultant.

    ## Action Space

    ``Discrete(2)``: ``0`` boring, ``1`` interesting.

    ## Observation Space

    ``Box(-1, 1, (n_features,), float32)``: a feature vector drawn uniformly afresh every step,
    independent of the actions and the rewards.

    ## Rewards

    Boring: ``Normal(mu_boring, sigma_boring^2)`` (``sigma_boring = 0`` by default: deterministic
    ``mu_boring = 0``). Interesting: ``Normal(mu_interesting, sigma_interesting^2)``, by default
    mean 1 and standard deviation 10 (the arms of the paper's fig 2).

    ## Starting State

    A random feature vector.

    ## Episode End

    The episode is truncated after ``episode_length`` steps; it never terminates, so a learner
    bootstraps through every step (``Q = E[r] + gamma max Q(s')``, as in a continuing bandit).

    ## Arguments

    ``gymnasium.make("asrn/DeepBandit-v0", n_features=8, mu_boring=0.0, sigma_boring=0.0,
    mu_interesting=1.0, sigma_interesting=10.0, episode_length=100)``
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        n_features: int = 8,
        mu_boring: float = 0.0,
        sigma_boring: float = 0.0,
        mu_interesting: float = 1.0,
        sigma_interesting: float = 10.0,
        episode_length: int = 100,
    ):
        self.n_features = check_int("n_features", n_features, minimum=1)
        self.mu = np.array([check_real("mu_boring", mu_boring), check_real("mu_interesting", mu_interesting)])
        self.sigma = np.array(
            [
                check_real("sigma_boring", sigma_boring, low=0.0),
                check_real("sigma_interesting", sigma_interesting, low=0.0),
            ]
        )
        self.episode_length = check_int("episode_length", episode_length, minimum=1)
        self.action_space = spaces.Discrete(2)
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(self.n_features,), dtype=np.float32)
        self._t = 0

    def _observe(self) -> np.ndarray:
        return self.np_random.uniform(-1.0, 1.0, size=self.n_features).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._t = 0
        return self._observe(), {}

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action must be 0 (boring) or 1 (interesting), got {action!r}")
        a = int(action)
        reward = float(self.mu[a] + self.sigma[a] * self.np_random.standard_normal())
        self._t += 1
        truncated = self._t >= self.episode_length
        return self._observe(), reward, False, truncated, {"interesting": a == INTERESTING}


__all__ = ["BORING", "INTERESTING", "DeepBanditEnv"]
