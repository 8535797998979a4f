"""Compiled kernel of ASRN's frozen apply phase (:meth:`asrn.scheme.ASRN.frozen_noise`).

A deep learner calls the frozen scheme once per gradient step on a small batch (32-256 update
magnitudes). Between torch's forward and backward passes the caches are cold, and each of the
dozen numpy calls of the vectorised bin rule then costs several microseconds: together several
percent of a small network's whole step. One compiled loop checks, bins and scales the batch in
a single call. Imported on first use, so ``import asrn`` does not load numba.
"""

from __future__ import annotations

import numpy as np
from numba import njit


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
        lo, hi = 0, n_edges  # binary search: lo = the number of edges <= x
        while lo < hi:
            mid = (lo + hi) // 2
            if edges[mid] <= x:
                lo = mid + 1
            else:
                hi = mid
        s = N[lo - 1] if lo > 0 else N[0]
        scale[i] = s
        total += s * s
    return total
