"""ASRN's calibration length for deep learners, in the unit it counts: learned transitions.

The scheme's ``calibration`` (K) counts the rewards it is handed. The tabular learner hands it one
per pull, so ``ASRNConfig()``'s K = 1000 is 1000 updates. An off-policy deep learner noising at
replay time (the default) hands it a whole replayed batch per gradient step: with DQN's batch of
32, K = 1000 is reached after 32 gradient steps, and ASRN then fits its bins to the TD errors of
a network that has barely started to learn. So for deep learners:

- :func:`calibration_for` states K in learned transitions from the run's own settings: by default
  a tenth of the transitions the learner learns from over the run, as the reference program's
  K is a tenth of the pulls (the deep experiments of this package use the same rule);
- the off-policy learners warn (:class:`EarlyFitWarning`) when their settings put the fit within
  the first :data:`EARLY_FIT_GRADIENT_STEPS` gradient steps.

This module imports neither torch nor Stable-Baselines3.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

from asrn._validate import check_int, check_real

EARLY_FIT_GRADIENT_STEPS = 50
"""An off-policy learner whose fit comes before this many gradient steps warns (:class:`EarlyFitWarning`)."""


class EarlyFitWarning(UserWarning):
    """ASRN's fit comes within the first few dozen gradient steps of an off-policy learner."""


def calibration_for(
    total_timesteps: int,
    *,
    batch_size: int,
    learning_starts: int = 0,
    train_freq: int = 1,
    gradient_steps: int = 1,
    n_envs: int = 1,
    fraction: float = 0.1,
    n_bins: int = 10,
) -> int:
    """K for an off-policy learner noising at replay: ``fraction`` of the transitions it learns from.

    Args:
        total_timesteps: environment steps of the run (what ``learn`` is given).
        batch_size: the learner's ``batch_size``: the samples of one gradient step.
        learning_starts: the learner's ``learning_starts``: steps before the first gradient step.
        train_freq: the learner's ``train_freq``, in steps.
        gradient_steps: the learner's ``gradient_steps``: gradient steps per training call.
        n_envs: the environments stepped together (a training call every ``train_freq`` steps of all of them).
        fraction: the share of the run's learned transitions that calibrate (default a tenth).
        n_bins: the scheme's bins: K is at least this.

    Returns:
        ``fraction * batch_size * G``, ``G`` the gradient steps of the run, and at least ``n_bins``:
        the fit then comes after ``fraction * G`` gradient steps.

    >>> calibration_for(20_000, batch_size=32, learning_starts=1000, train_freq=4)  # 4750 gradient steps
    15200
    """
    total = check_int("total_timesteps", total_timesteps, minimum=1)
    batch = check_int("batch_size", batch_size, minimum=1)
    starts = check_int("learning_starts", learning_starts, minimum=0)
    freq = check_int("train_freq", train_freq, minimum=1)
    steps = check_int("gradient_steps", gradient_steps, minimum=1)
    envs = check_int("n_envs", n_envs, minimum=1)
    share = check_real("fraction", fraction, low=0.0, high=1.0, low_open=True)
    bins = check_int("n_bins", n_bins, minimum=1)
    updates = max(total - starts, 0) // (freq * envs) * steps
    return max(int(share * updates * batch), bins)


def gradient_steps_to_fit(config: Any, batch_size: int) -> int:
    """The gradient step at which a scheme of ``config`` fits, noising at replay with ``batch_size``."""
    return math.ceil((config.wait + config.calibration + 1) / batch_size)


def warn_if_early_fit(config: Any, batch_size: int, algorithm: str, stacklevel: int) -> None:
    """:class:`EarlyFitWarning` when a replay-time scheme of ``config`` fits within the first
    :data:`EARLY_FIT_GRADIENT_STEPS` gradient steps (a periodic scheme: its first fit)."""
    steps = gradient_steps_to_fit(config, batch_size)
    if steps >= EARLY_FIT_GRADIENT_STEPS:
        return
    wanted = EARLY_FIT_GRADIENT_STEPS * batch_size
    warnings.warn(
        f"{algorithm}: ASRN fits after {steps} gradient step(s): calibration={config.calibration} counts learned "
        f"transitions, {batch_size} (batch_size) per gradient step, so its bins would be those of a barely trained "
        f"network; give calibration >= {wanted} (asrn.learners.calibration_for gives a tenth of a run's)",
        EarlyFitWarning,
        stacklevel=stacklevel,
    )


__all__ = ["EARLY_FIT_GRADIENT_STEPS", "EarlyFitWarning", "calibration_for", "gradient_steps_to_fit"]
