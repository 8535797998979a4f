"""The ASRN fit inside the compiled kernels: the same result as :func:`asrn.scheme.fit`.

Each agent fits on its own calibration pairs, inside the parallel loop, into preallocated arrays;
:func:`fast_fit` exposes the fit on rows of ``(v, r)`` so that it can be checked against the
scheme's numpy version.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from asrn._scheme_kernels import bin_of
from asrn._validate import check_choice, check_int

_U64 = np.uint64


@njit
def _stable_argsort(v):
    """Indices that sort ``v`` (finite, >= 0) ascending, ties in arrival order.

    An LSD radix sort on the IEEE-754 bits, which are ordered like the values for non-negative
    doubles; radix sorting is stable by construction and, for the ~1000 samples of a calibration,
    several times faster than a comparison merge sort. Byte passes on which all keys agree are
    skipped.
    """
    n = v.shape[0]
    # Keys travel with their indices so that every pass reads them in order.
    keys = v.copy().view(np.uint64)
    keys_tmp = np.empty(n, dtype=np.uint64)
    idx = np.arange(n)
    tmp = np.empty(n, dtype=np.int64)
    count = np.empty(256, dtype=np.int64)
    for byte in range(8):
        shift = _U64(8 * byte)
        count[:] = 0
        for j in range(n):
            count[np.intp((keys[j] >> shift) & _U64(0xFF))] += 1
        if count.max() == n:
            continue
        pos = 0
        for c in range(256):
            k = count[c]
            count[c] = pos
            pos += k
        for j in range(n):
            key = keys[j]
            c = np.intp((key >> shift) & _U64(0xFF))
            keys_tmp[count[c]] = key
            tmp[count[c]] = idx[j]
            count[c] += 1
        idx, tmp = tmp, idx
        keys, keys_tmp = keys_tmp, keys
    return idx


@njit
def fit_into(v, r, n_bins, uniform, edges, noise):
    """Fit ASRN on ``(v, r)`` (paper eqs. 2-3); write the edges and ``N_b`` into the given arrays.

    Quantile binning: a stable sort by ``v`` (ties keep arrival order), ``K // B`` samples per
    bin, remainder dropped, lower edge = smallest ``v`` of the bin. Uniform: equal-width bins over
    ``[min v, max v]``, samples placed by the apply rule. ``S_b`` with ddof 0; an empty bin has
    ``S_b = 0``. Returns ``S``.
    """
    K = v.shape[0]
    S = np.zeros(n_bins)
    if not uniform:
        order = _stable_argsort(v)
        step = K // n_bins
        for b in range(n_bins):
            edges[b] = v[order[b * step]]
            mean = 0.0
            for j in range(b * step, (b + 1) * step):
                mean += r[order[j]]
            mean /= step
            var = 0.0
            for j in range(b * step, (b + 1) * step):
                d = r[order[j]] - mean
                var += d * d
            S[b] = math.sqrt(var / step)
    else:
        lo = v.min()
        hi = v.max()
        for b in range(n_bins):
            edges[b] = lo + (hi - lo) * (b / n_bins)
        count = np.zeros(n_bins, dtype=np.int64)
        total = np.zeros(n_bins)
        member = np.empty(K, dtype=np.int64)
        for j in range(K):
            b = bin_of(v[j], edges, n_bins)
            member[j] = b
            count[b] += 1
            total[b] += r[j]
        for b in range(n_bins):
            if count[b] > 0:
                total[b] /= count[b]
        var = np.zeros(n_bins)
        for j in range(K):
            d = r[j] - total[member[j]]
            var[member[j]] += d * d
        for b in range(n_bins):
            if count[b] > 0:
                S[b] = math.sqrt(var[b] / count[b])
    s_max = S.max()
    for b in range(n_bins):
        noise[b] = math.sqrt(max(s_max * s_max - S[b] * S[b], 0.0))
    return S


@njit(cache=True)
def _fit_kernel(v, r, n_bins, uniform):
    n = v.shape[0]
    edges = np.empty((n, n_bins))
    S = np.empty((n, n_bins))
    N = np.empty((n, n_bins))
    for i in range(n):
        S[i] = fit_into(v[i], r[i], n_bins, uniform, edges[i], N[i])
    return edges, S, N


def fast_fit(v: np.ndarray, r: np.ndarray, n_bins: int = 10, binning: str = "quantile"):
    """The in-kernel ASRN fit on rows of ``(v, r)``: ``(edges, S, N)``, each ``(rows, n_bins)``.

    Exposed so that it can be checked against :func:`asrn.scheme.fit`.
    """
    v = np.ascontiguousarray(np.atleast_2d(v), dtype=np.float64)
    r = np.ascontiguousarray(np.atleast_2d(r), dtype=np.float64)
    n_bins = check_int("n_bins", n_bins, minimum=1)
    check_choice("binning", binning, ("quantile", "uniform"))
    if v.shape != r.shape or v.shape[-1] < n_bins:
        raise ValueError(f"v and r must have one shape with at least n_bins samples per row, got {v.shape}")
    return _fit_kernel(v, r, n_bins, binning == "uniform")
