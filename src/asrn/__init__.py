"""asrn: Adaptive Symmetric Reward Noising for reinforcement learning.

The scheme lives in :mod:`asrn.scheme`, the environments in :mod:`asrn.envs`, the learners in
:mod:`asrn.learners`, the paper's experiments in :mod:`asrn.experiments` and the command line in
:mod:`asrn.cli`.
"""

from asrn.scheme import ASRN, ASRNBatch, ASRNConfig, ASRNFit, UniformNoise, bin_index, fit, noise_std, noised_rewards

__version__ = "0.1.0"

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
