"""The compiled hot-path kernels against the numpy definitions they replace."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from asrn._scheme_kernels import frozen_scale
from asrn.learners._kernels import abs_td, add_noise
from asrn.scheme import ASRNFit, noise_std

finite = st.floats(min_value=0.0, max_value=100.0, allow_nan=False, width=64)


@settings(max_examples=60, deadline=None)
@given(
    edges=st.lists(st.sampled_from([0.0, 0.5, 1.0, 2.0, 7.5]), min_size=1, max_size=6),
    v=st.lists(st.one_of(finite, st.sampled_from([0.0, 0.5, 1.0, 2.0, 7.5])), min_size=0, max_size=40),
    seed=st.integers(0, 2**16),
)
def test_frozen_scale_is_the_bin_rule(edges, v, seed):
    # Sorted edges with ties (equal v lands in the last of equal edges), v on, between and below edges.
    edges_a = np.sort(np.asarray(edges))
    N = np.random.default_rng(seed).uniform(0.0, 5.0, edges_a.size)
    v_a = np.asarray(v, dtype=np.float64)
    scale = np.empty(v_a.size)
    total = frozen_scale(v_a, edges_a, N, scale)
    expected = noise_std(v_a, ASRNFit(edges=edges_a, S=np.zeros_like(N), N=N))
    np.testing.assert_array_equal(scale, expected)
    assert total == pytest.approx(float(expected @ expected))


@pytest.mark.parametrize("bad", [-1e-9, np.nan, np.inf, -np.inf])
def test_frozen_scale_refuses_what_is_not_a_magnitude(bad):
    v = np.array([0.3, bad, 0.1])
    assert frozen_scale(v, np.array([0.0, 0.2]), np.array([1.0, 0.0]), np.empty(3)) == -1.0


def test_abs_td_and_add_noise_match_numpy():
    rng = np.random.default_rng(0)
    y, q = (rng.standard_normal((32, 1)).astype(np.float32) for _ in range(2))
    np.testing.assert_array_equal(abs_td(y, q), np.abs(y - q).ravel().astype(np.float64))
    noise = rng.standard_normal(32)
    expected = (y.astype(np.float64) + noise[:, None]).astype(np.float32)
    add_noise(y, noise)
    np.testing.assert_array_equal(y, expected)
