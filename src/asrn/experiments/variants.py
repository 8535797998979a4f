"""The three reward treatments the paper's fig 7 compares, shared by every deep experiment.

- ``none``: raw rewards;
- ``uniform``: the non-adaptive baseline, ``Normal(r, sigma^2)`` for every reward (an env wrapper,
  :class:`asrn.envs.wrappers.UniformRewardNoise`);
- ``asrn``: the learner noises rewards by bin (:class:`asrn.learners.dqn.ASRNDQN`).
"""

from __future__ import annotations

import numpy as np

from asrn._validate import check_choice, check_int
from asrn.scheme import ASRNConfig

VARIANTS = ("none", "uniform", "asrn")


def asrn_config(variant: str, calibration: int, n_bins: int) -> ASRNConfig | None:
    """The learner's ASRN settings for ``variant``: a config for ``asrn``, ``None`` otherwise."""
    check_choice("variant", variant, VARIANTS)
    return ASRNConfig(calibration=calibration, n_bins=n_bins) if variant == "asrn" else None


def int_seed(seed: int | np.random.SeedSequence) -> int:
    """The integer seed a deep experiment (SB3) takes.

    A sweep passes the bare int with ``seeding="common"`` (so a unit equals a direct call) and a
    :class:`numpy.random.SeedSequence` with ``"independent"``; the latter is reduced to 31 bits.
    """
    if isinstance(seed, np.random.SeedSequence):
        return int(seed.generate_state(1)[0] & 0x7FFFFFFF)
    return check_int("seed", seed, minimum=0)
