"""ASRN between a Gymnasium environment and a tabular Q-learner: a wrapper that asks the learner for v.

Run: python examples/gymnasium_asrn_wrapper.py (a few seconds)."""

import gymnasium as gym
import numpy as np

import asrn
from asrn import ASRN, ASRNConfig


class ASRNReward(gym.Wrapper):
    """Rewards noised by ASRN; ``update_size(action, reward)`` is the learner's |alpha * delta|."""

    def __init__(self, env, update_size, config=None, seed=0):
        super().__init__(env)
        self.update_size, self.scheme = update_size, ASRN(config or ASRNConfig(), rng=np.random.default_rng(seed))

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["raw_reward"] = reward
        return obs, self.scheme(self.update_size(action, reward), reward), terminated, truncated, info


gym.register_envs(asrn)
alpha, gamma, q = 0.1, 0.9, np.array([0.0, 10.0])
env = ASRNReward(gym.make("asrn/BrokenArmedBandit-v0"),
                 update_size=lambda a, r: abs(alpha * (r + gamma * q[a] - q[a])),
                 config=ASRNConfig(calibration=1000))
env.reset(seed=0)
rng, eps = np.random.default_rng(1), 1.0
for _ in range(10_000):
    eps *= 0.999
    a = int(rng.integers(2)) if rng.random() < eps else int(q[1] > q[0])
    _, r, *_ = env.step(a)
    q[a] += alpha * (r + gamma * q[a] - q[a])
print("Q:", q.round(2), "noise per bin:", env.scheme.N.round(2))
