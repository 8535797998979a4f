"""The scheme's maths compiled: the bin rule (shared by the bandit simulator's kernels) and the
frozen apply phase of :meth:`asrn.scheme.ASRN.frozen_noise`.

A deep learner calls the frozen scheme once per gradient step on a small batch (32-256 update
magnitudes). Between torch's forward and backward passes the caches are cold, and each of the
dozen numpy calls of the vectorised bin rule then costs several microseconds: together several
percent of a small network's whole step. One compiled loop checks, bins and scales the batch in
a single call. Imported on first use, so ``import asrn`` does not load numba.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(inline="always")
def bin_of(v, edges, n_bins):
    """The largest ``b`` with ``edges[b] <= v``; 0 below every edge (the top bin is open): the rule
    of :func:`asrn.scheme.bin_index`.

    Edges ascend, so that ``b`` is the count of edges ``1..B-1`` at or below ``v``: counted without
    branches, since where ``v`` falls is unpredictable from one update to the next.
    """
    b = 0
    for j in range(1, n_bins):
        b += edges[j] <= v
    return b


@njit(cache=True, nogil=True)
def frozen_scale(v: np.ndarray, edges: np.ndarray, N: np.ndarray, scale: np.ndarray) -> float:
    """``scale[i] = N_b`` for the bin ``b`` of ``v[i]``; return ``sum_i scale[i]^2``.

    The bin is the largest ``b`` with ``edges[b] <= v[i]``, 0 below every edge (the rule of
    :func:`asrn.scheme.bin_index`). Returns -1.0, with ``scale`` partly written, as soon as a ``v``
    is not a finite number >= 0.
    """
    n_edges = edges.shape[0]
    total = 0.0
    for i in range(v.shape[0]):
        x = v[i]
        if not (x >= 0.0 and x < np.inf):
            return -1.0
        s = N[bin_of(x, edges, n_edges)]
        scale[i] = s
        total += s * s
    return total
