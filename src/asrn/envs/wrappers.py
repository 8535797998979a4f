"""Gymnasium wrappers: ASRN between an environment and any learner, and the non-adaptive baseline.

:class:`ASRNReward` applies ASRN to every reward the environment pays, with the update magnitude
``v`` a function of the transition that the learner supplies (how far the raw reward moves its own
estimate). :class:`UniformRewardNoise` is the paper's "reward noising, sigma = 0.1" curve of fig 7:
the same Gaussian noise on every reward, whatever the area of the environment. Both draw from a
generator of their own, never from the wrapped environment's ``np_random``, so wrapping an
environment does not change a single number the environment itself produces.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple, SupportsFloat

import gymnasium as gym
import numpy as np

from asrn._validate import check_int, check_real
from asrn.scheme import ASRN, ASRNConfig, UniformNoise

_WRAPPER_STREAM = 0x554E  # spawn key: the wrapper's stream differs from the env's for the same seed
_ASRN_STREAM = 0x4153  # and the ASRN wrapper's from the uniform one's, so that both can be stacked


class Transition(NamedTuple):
    """One step of the wrapped environment, as :class:`ASRNReward` hands it to ``update_size``."""

    obs: Any
    """The observation the action was taken in."""
    action: Any
    reward: float
    """The raw reward the environment paid."""
    next_obs: Any
    terminated: bool
    truncated: bool
    info: dict[str, Any]


class ASRNReward(gym.Wrapper):
    """Rewards noised by ASRN: ``r' ~ Normal(r, N_b^2)``, ``b`` the bin of the learner's update magnitude.

    ASRN's bin of a reward depends on ``v``, how far that reward moves the *learner's* estimate,
    which the environment cannot know; the learner supplies it as a function of the transition,
    called at every step with the raw reward, before the noised reward is returned. For a tabular
    Q-learner, ``v = |alpha * (r + gamma * max_a' Q(s', a') - Q(s, a))|``; for any learner, the size
    of the update the raw reward would make (its TD error under its current estimate, say).

    Args:
        env: the environment to wrap.
        update_size: ``update_size(t) -> v``, ``t`` a :class:`Transition` (``t.obs``, ``t.action``,
            ``t.reward`` raw, ``t.next_obs``, ``t.terminated``, ``t.truncated``, ``t.info``); ``v`` a
            finite number ``>= 0``.
        config: the scheme's settings (:class:`asrn.scheme.ASRNConfig`; ``calibration`` counts the
            steps of the wrapped environment, every one of which is a reward learned from).
        seed: seeds the wrapper's own generator once, for good; without it, as
            :class:`UniformRewardNoise`: (re)seeded from every ``reset(seed=s)``, fresh entropy before.

    ``info["raw_reward"]`` and ``info["update_size"]`` hold the step's raw reward and ``v``.
    :attr:`scheme` is the :class:`asrn.scheme.ASRN` instance: its phase, bins and noise, and its
    state for saving (:meth:`asrn.scheme.ASRN.state_dict`). The scheme lives across episodes.

    >>> import gymnasium as gym, numpy as np, asrn
    >>> q = np.zeros(2)
    >>> env = ASRNReward(gym.make("asrn/BrokenArmedBandit-v0"),
    ...                  update_size=lambda t: abs(0.1 * (t.reward + 0.9 * q[t.action] - q[t.action])),
    ...                  config=ASRNConfig(calibration=100), seed=0)
    """

    def __init__(
        self,
        env: gym.Env,
        update_size: Callable[[Transition], float],
        config: ASRNConfig | None = None,
        seed: int | None = None,
    ):
        super().__init__(env)
        if not callable(update_size):
            raise ValueError(
                f"update_size must be a function of the transition returning v >= 0, got {type(update_size).__name__}"
            )
        if config is not None and not isinstance(config, ASRNConfig):
            raise ValueError(f"config must be an asrn.scheme.ASRNConfig or None, got {type(config).__name__}")
        self.update_size = update_size
        self._fixed_seed = None if seed is None else check_int("seed", seed, minimum=0)
        self.scheme = ASRN(config, rng=_child_generator(self._fixed_seed, _ASRN_STREAM))
        self._obs: Any = None

    @property
    def noise_rng(self) -> np.random.Generator:
        """The wrapper's own generator (the scheme's)."""
        return self.scheme.rng

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None and self._fixed_seed is None:
            self.scheme.rng = _child_generator(seed, _ASRN_STREAM)
        obs, info = super().reset(seed=seed, options=options)
        self._obs = obs
        return obs, info

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        raw = float(reward)
        v = self.update_size(Transition(self._obs, action, raw, obs, bool(terminated), bool(truncated), info))
        try:
            v = float(v)
        except (TypeError, ValueError):
            raise ValueError(f"update_size must return a number (v >= 0), got {type(v).__name__}") from None
        if not (np.isfinite(v) and v >= 0):
            raise ValueError(
                f"update_size must return a finite number >= 0 (the size of the learner's update), got {v}"
            )
        used = float(self.scheme(v, raw))
        info = {**info, "raw_reward": raw, "update_size": v}
        self._obs = obs
        return obs, used, terminated, truncated, info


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
        self._noise = UniformNoise(self.sigma, rng=_child_generator(self._fixed_seed, _WRAPPER_STREAM))

    @property
    def noise_rng(self) -> np.random.Generator:
        """The wrapper's own generator."""
        return self._noise.rng

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None and self._fixed_seed is None:
            self._noise.rng = _child_generator(seed, _WRAPPER_STREAM)
        return super().reset(seed=seed, options=options)

    def reward(self, reward: SupportsFloat) -> float:
        return float(self._noise(None, float(reward)))


def _child_generator(seed: int | None, stream: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(stream,)))


__all__ = ["ASRNReward", "Transition", "UniformRewardNoise"]
