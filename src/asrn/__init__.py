"""asrn: Adaptive Symmetric Reward Noising for reinforcement learning.

The scheme lives in :mod:`asrn.scheme`, the environments in :mod:`asrn.envs`, the learners in
:mod:`asrn.learners`, the paper's experiments in :mod:`asrn.experiments`, sweeps over seeds in
:mod:`asrn.sweep`, their statistics in :mod:`asrn.stats` and the command line in :mod:`asrn.cli`
(also ``python -m asrn``).

Importing the package registers its Gymnasium ids (``asrn/TwoArmedBandit-v0``,
``asrn/BrokenArmedBandit-v0``, ...; :data:`asrn.envs.ENV_IDS`) and stays light: numpy and
Gymnasium only, never torch, Stable-Baselines3, Ray, highway-env or matplotlib.
"""

import asrn.envs  # noqa: F401  (registers the Gymnasium ids)
from asrn.scheme import ASRN, ASRNBatch, ASRNConfig, ASRNFit, UniformNoise, bin_index, fit, noise_std, noised_rewards

__version__ = "0.2.0"

__all__ = [
    "ASRN",
    "ASRNBatch",
    "ASRNConfig",
    "ASRNFit",
    "UniformNoise",
    "__version__",
    "bin_index",
    "fit",
    "noise_std",
    "noised_rewards",
]
