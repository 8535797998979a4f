"""Learner-side reboot actions of "rebooted" ASRN, for any learner.

The follow-up paper (Noulawe Tchamanbe and Melatagia Yonta, 2021) keeps the scheme and *reboots* it:
with ``refit="periodic"`` the scheme's own procedure starts over every ``period`` rewards (``K``
recorded un-noised, one passed unchanged at the fit, then the new fit applies). At
the same moments the learner may act too:

- reset its exploration rate to its start (``rasrn-eps``, ``rasrn-eps-alpha``);
- multiply its learning rate by a factor (``rasrn-eps-alpha``: 0.5, "stepwise alpha decay").

The reboots are the scheme's, never a second clock: :func:`reboot_due` reads them off the scheme
(its settings and the rewards it has seen), so a learner only asks, before it acts, whether the
reward it is about to learn from starts the procedure over. Users:

- the tabular learner (:class:`asrn.learners.tabular.TabularQAgent` and
  :func:`~asrn.learners.tabular.run_tabular`), through :class:`~asrn.learners.tabular.TabularConfig`'s
  ``reboot_epsilon`` and ``reboot_alpha`` (and the decay floor ``epsilon_min``);
- the compiled simulator (:func:`asrn.learners.fast.simulate`), with the same settings;
- the Stable-Baselines3 adapters, through :class:`asrn.learners.sb3_reboot.RebootCallback`.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def reboot_due(scheme: Any) -> bool:
    """Whether the next reward the scheme sees starts its procedure over (a reboot).

    ``scheme`` is an :class:`asrn.scheme.ASRN` or :class:`asrn.scheme.ASRNBatch` (anything with
    ``config`` and ``seen``). Only ``refit="periodic"`` reboots: at rewards ``wait + m * period``,
    ``m >= 1`` (0-based), where the scheme's counter restarts. For a learner that feeds one reward
    per step from the start, these are the steps ``i != 0`` with ``i % period == 0`` (wait 0).
    """
    cfg = scheme.config
    if cfg.refit != "periodic":
        return False
    n = scheme.seen - cfg.wait
    return n > 0 and n % cfg.period == 0


def reboot_count(scheme: Any) -> int:
    """Reboots so far: the number of rewards ``wait + m * period`` (``m >= 1``) the scheme has seen
    or is about to see next (a reboot counts as soon as :func:`reboot_due` says so)."""
    cfg = scheme.config
    if cfg.refit != "periodic":
        return 0
    return max(0, scheme.seen - cfg.wait) // cfg.period


def reboot_pulls(asrn: Any, n_pulls: int) -> np.ndarray:
    """The pulls (0-based) of a ``n_pulls``-pull game, one reward per pull, at which the scheme of
    ``asrn`` (an :class:`asrn.scheme.ASRNConfig`, or ``None``) reboots: for the figures' marks."""
    if asrn is None or asrn.refit != "periodic":
        return np.zeros(0, dtype=np.int64)
    return np.arange(asrn.wait + asrn.period, n_pulls, asrn.period, dtype=np.int64)


def reboot_learner(config: Any, epsilon: float, alpha: float) -> tuple[float, float]:
    """The learner's exploration rate and learning rate after a reboot: epsilon back to
    ``config.epsilon`` when ``config.reboot_epsilon``, alpha times ``config.reboot_alpha``."""
    if config.reboot_epsilon:
        epsilon = config.epsilon
    return epsilon, alpha * config.reboot_alpha
