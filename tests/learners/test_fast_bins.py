"""The kernels' vector bin count equals the rule of ``bin_of`` over the padded edges."""

import numpy as np
import pytest
from numba import njit

from asrn._scheme_kernels import bin_of
from asrn.learners.fast._bins import count_at_or_below
from asrn.learners.fast._kernel import PADDED_EDGES


@njit
def _vector_bins(edges, vs):
    out = np.empty(vs.shape[0], np.int64)
    for i in range(vs.shape[0]):
        out[i] = count_at_or_below(edges, 0, vs[i], 0xFE) + count_at_or_below(edges, 8, vs[i], 0xFF)
    return out


@njit
def _count(edges, start, v, mask):
    return count_at_or_below(edges, start, v, mask)


@pytest.mark.parametrize("n_bins", [1, 2, 5, 8, 9, 10, 16])
def test_vector_count_is_bin_of(n_bins):
    rng = np.random.default_rng(n_bins)
    fitted = np.sort(rng.exponential(size=n_bins))
    if n_bins >= 3:
        fitted[1:3] = fitted[1]  # tied edges
    edges = np.full(PADDED_EDGES, np.inf)
    edges[:n_bins] = fitted[:n_bins]
    vs = np.concatenate([rng.exponential(size=2000) * 1.5, fitted, np.nextafter(fitted, 0.0), [0.0, -0.0, 5e-324]])
    expected = np.array([bin_of(v, edges, n_bins) for v in vs])
    assert expected.max() == n_bins - 1 and expected.min() == 0
    assert np.array_equal(_vector_bins(edges, vs), expected)


def test_vector_count_masks_lanes_and_ignores_nan():
    edges = np.arange(16, dtype=float)
    assert _count(edges, 0, 3.0, 0xFF) == 4  # edges 0, 1, 2, 3
    assert _count(edges, 0, 3.0, 0xFE) == 3  # lane 0 left out
    assert _count(edges, 8, 100.0, 0xFF) == 8
    assert _count(edges, 8, 7.5, 0xFF) == 0
    assert _count(edges, 0, float("nan"), 0xFF) == 0
