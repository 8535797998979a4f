"""ASRNDQN on the deep broken-armed bandit with the consultant experiment's settings.

Run: python examples/sb3_dqn_deep_bandit.py (needs asrn[deep]; about 10 s of training on one thread)."""

import gymnasium as gym
import numpy as np
import torch

import asrn
from asrn.learners import ASRNDQN
from asrn.scheme import ASRNConfig

torch.set_num_threads(1)                     # small networks: one thread is the fastest here
gym.register_envs(asrn)
model = ASRNDQN("MlpPolicy", gym.make("asrn/DeepBandit-v0"), asrn=ASRNConfig(calibration=4400),
                gamma=0.9, learning_rate=1e-3, buffer_size=2000, learning_starts=500, train_freq=4,
                target_update_interval=250, exploration_fraction=0.5, exploration_final_eps=0.02,
                policy_kwargs={"net_arch": [64, 64]}, seed=0)
model.learn(6000)                            # SB3 callbacks, logger, tensorboard_log, vectorised envs as usual
print("noise per bin:", model.asrn_scheme.N.round(1), "RMS noise:", round(model.asrn_scheme.noise_rms, 2))
obs = np.random.default_rng(0).uniform(-1, 1, (1000, 8)).astype(np.float32)
print("greedy choice interesting on", model.predict(obs, deterministic=True)[0].mean(), "of fresh observations")
model.save("dqn_asrn.zip")                   # the fitted scheme is stored as JSON inside the zip
model = ASRNDQN.load("dqn_asrn.zip", env=model.get_env())   # training continues identically
