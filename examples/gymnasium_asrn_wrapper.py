"""ASRN between a Gymnasium environment and a tabular Q-learner: asrn.wrappers.ASRNReward, given the learner's v.

Five agents on the broken-armed bandit, each with its own wrapped environment.
Run: python examples/gymnasium_asrn_wrapper.py (a few seconds)."""

import gymnasium as gym
import numpy as np

import asrn
from asrn import ASRNConfig
from asrn.wrappers import ASRNReward

gym.register_envs(asrn)
alpha, gamma = 0.1, 0.9
for seed in range(5):
    q = np.array([0.0, 10.0])
    # v: how far the raw reward of the transition t would move the learner's Q(a), |alpha * delta|.
    env = ASRNReward(gym.make("asrn/BrokenArmedBandit-v0"),
                     update_size=lambda t, q=q: abs(alpha * (t.reward + gamma * q[t.action] - q[t.action])),
                     config=ASRNConfig(calibration=1000), seed=seed)
    env.reset(seed=seed)
    rng, eps = np.random.default_rng(seed + 1), 1.0
    for _ in range(10_000):
        eps *= 0.999
        a = int(rng.integers(2)) if rng.random() < eps else int(q[1] > q[0])
        _, r, *_ = env.step(a)                     # r: the reward to learn from (noised once calibrated)
        q[a] += alpha * (r + gamma * q[a] - q[a])
    print(f"agent {seed}: prefers the {'interesting' if q[1] > q[0] else 'boring'} arm; noise per bin",
          env.scheme.N.round(1))
