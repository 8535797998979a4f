"""Gymnasium wrappers, by their short path: :class:`ASRNReward` (ASRN between an environment and any
learner) and :class:`UniformRewardNoise` (the paper's non-adaptive baseline). They live in
:mod:`asrn.envs.wrappers`."""

from asrn.envs.wrappers import ASRNReward, Transition, UniformRewardNoise

__all__ = ["ASRNReward", "Transition", "UniformRewardNoise"]
