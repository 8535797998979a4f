"""The manipulative consultant in deep RL (paper section 2, fig 3 for deep learners).

The paper's consultant is a learner whose loss is low where the environment is boring and high
where it is interesting, and which so pulls its agent toward the boring area. Here a
Stable-Baselines3 learner with ASRN (:mod:`asrn.learners`) learns the deep broken-armed bandit
(boring choice: reward 0 always; interesting choice: mean 1, std 10; a fresh random observation
every step): :class:`~asrn.envs.deep_bandit.DeepBanditEnv` for DQN, PPO and A2C,
:class:`~asrn.envs.deep_bandit.ContinuousDeepBanditEnv` for SAC and TD3. Variants
(:mod:`asrn.experiments.deep`): ``none``, ``uniform`` (the paper's sigma 0.1), ``asrn``, and the
controls ``uniform-matched``, ``normalized`` and, for DQN, ``qrdqn``.

Per seed it records the TD losses of the learned boring and interesting transitions over training
and the score: the fraction of fresh observations on which the final greedy policy picks the
interesting choice (success: more than half).

- :mod:`~asrn.experiments.consultant.config`: :data:`ALGORITHMS`, the one table of each learner's
  hyper-parameters, and :class:`ConsultantConfig`;
- :mod:`~asrn.experiments.consultant.run`: one run (needs the deep extra);
- :mod:`~asrn.experiments.consultant.experiment`: many seeds of every variant, resumably, through
  the sweep runner;
- :mod:`~asrn.experiments.consultant.report` and :mod:`~asrn.experiments.consultant.plot`:
  ``summary.json`` and the figures, from the saved files alone;
- :mod:`~asrn.experiments.consultant.cli`: ``asrn consultant`` and ``asrn reproduce consultant``.

Importing this package registers the sweep experiment ``consultant``; it imports neither torch nor
Stable-Baselines3.
"""

from asrn.experiments.consultant import sweep as _sweep  # noqa: F401  (registers the sweep entry)
from asrn.experiments.consultant.cli import register, reproduce_consultant
from asrn.experiments.consultant.config import ALGORITHMS, SMOKE_STEPS, Algorithm, ConsultantConfig, ConsultantParams
from asrn.experiments.consultant.experiment import run_consultant

__all__ = [
    "ALGORITHMS",
    "SMOKE_STEPS",
    "Algorithm",
    "ConsultantConfig",
    "ConsultantParams",
    "register",
    "reproduce_consultant",
    "run_consultant",
]
