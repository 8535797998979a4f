"""Gymnasium wrappers: the non-adaptive reward-noise baseline.

:class:`UniformRewardNoise` is the paper's "reward noising, sigma = 0.1" curve of fig 7: the same
Gaussian noise on every reward, whatever the area of the environment. It draws from a generator of
its own, never from the wrapped environment's ``np_random``, so wrapping an environment does not
change a single number the environment itself produces.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from asrn._validate import check_int, check_real
from asrn.scheme import UniformNoise

_WRAPPER_STREAM = 0x554E  # spawn key: the wrapper's stream differs from the env's for the same seed


class UniformRewardNoise(gym.RewardWrapper):
    """Add ``Normal(0, sigma^2)`` noise to every reward (the paper's uniform baseline).

    Args:
        env: the environment to wrap.
        sigma: the noise standard deviation (the paper uses 0.1).
        seed: seeds the wrapper's own generator once, for good. Without it, the generator is
            (re)seeded from every ``reset(seed=s)`` with a child of ``SeedSequence(s)`` that is
            independent of the environment's stream; before any seeded reset it uses fresh entropy.

    The wrapper's generator is never the wrapped env's ``np_random``, so the observations, rewards
    and terminations of the wrapped environment are exactly those it produces unwrapped.
    """

    def __init__(self, env: gym.Env, sigma: float = 0.1, seed: int | None = None):
        super().__init__(env)
        self.sigma = check_real("sigma", sigma, low=0.0)
        self._fixed_seed = None if seed is None else check_int("seed", seed, minimum=0)
        self._noise = UniformNoise(self.sigma, rng=_child_generator(self._fixed_seed))

    @property
    def noise_rng(self) -> np.random.Generator:
        """The wrapper's own generator."""
        return self._noise.rng

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None and self._fixed_seed is None:
            self._noise.rng = _child_generator(seed)
        return super().reset(seed=seed, options=options)

    def reward(self, reward: SupportsFloat) -> float:
        return float(self._noise(None, float(reward)))


def _child_generator(seed: int | None) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(_WRAPPER_STREAM,)))


__all__ = ["UniformRewardNoise"]
