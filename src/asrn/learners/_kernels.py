"""Compiled helpers of the off-policy hot path (:meth:`asrn.learners._sb3.OffPolicyASRN.asrn_target`).

They run at every gradient step, between torch's forward and backward passes, where the caches are
cold and each numpy call costs microseconds (a float32 difference, its absolute value, a cast to
float64, a mixed-type in-place add: some 30 us per step together, measured inside DQN's step on
CartPole); each helper is one call. Imported on first use of the hot path.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def abs_td(y: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``|y - q|`` of two ``(n, 1)`` columns (the difference in their own type, as torch's), as float64 ``(n,)``."""
    out = np.empty(y.shape[0])
    for i in range(y.shape[0]):
        out[i] = abs(np.float64(y[i, 0] - q[i, 0]))
    return out


@njit(cache=True, nogil=True)
def add_noise(y: np.ndarray, noise: np.ndarray) -> None:
    """``y += noise`` in place (``y`` an ``(n, 1)`` column, ``noise`` float64): each sum rounded once to y's type."""
    for i in range(y.shape[0]):
        y[i, 0] = y[i, 0] + noise[i]
