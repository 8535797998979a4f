"""Statistics over seeds against independent references: scipy's bootstrap, trim_mean, binomtest."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as sps

from asrn.stats import (
    bootstrap_ci,
    iqm,
    iqm_ci,
    median_ci,
    pooled_iqm,
    pooled_mean,
    stratified_bootstrap_ci,
    wilson_interval,
)

B = 20000
"""Resamples on both sides; percentile endpoints then agree to a few thousandths of the data's scale."""


def test_wilson_hand_value():
    # 8 of 10 at 95%: centre (0.8 + z^2/20) / (1 + z^2/10), z = 1.959964; worked by hand.
    est = wilson_interval(8, 10)
    assert est.value == 0.8
    assert est.low == pytest.approx(0.49016, abs=1e-5)
    assert est.high == pytest.approx(0.94332, abs=1e-5)


@pytest.mark.parametrize(
    ("k", "n", "conf"), [(0, 50, 0.95), (1, 7, 0.9), (40, 50, 0.95), (50, 50, 0.99), (13, 999, 0.8)]
)
def test_wilson_matches_scipy(k, n, conf):
    ref = sps.binomtest(k, n).proportion_ci(confidence_level=conf, method="wilson")
    est = wilson_interval(k, n, confidence=conf)
    assert est.low == pytest.approx(ref.low, abs=1e-12)
    assert est.high == pytest.approx(ref.high, abs=1e-12)


@pytest.mark.parametrize("n", [1, 2, 7, 40, 50, 999, 1000, 10**6])
def test_wilson_bounds_never_cross_the_value_at_0_and_n_of_n(n):
    # Unclamped, 0 of 1000 gave low = 2.2e-19 > 0.0 = value (rounding of centre - half).
    zero, full = wilson_interval(0, n), wilson_interval(n, n)
    assert zero.value == 0.0 and zero.low == 0.0 and 0.0 < zero.high <= 1.0
    assert full.value == 1.0 and full.high == 1.0 and 0.0 <= full.low < 1.0
    for k in (0, 1, n // 2, n - 1, n):
        est = wilson_interval(max(0, min(k, n)), n)
        assert 0.0 <= est.low <= est.value <= est.high <= 1.0


def _scipy_ci(data, statistic, seed=123):
    res = sps.bootstrap(data, statistic, n_resamples=B, method="percentile", random_state=seed, vectorized=True)
    return res.confidence_interval.low, res.confidence_interval.high


def test_bootstrap_mean_matches_scipy():
    x = np.random.default_rng(1).normal(2.0, 1.0, 30)
    est = bootstrap_ci(x, np.mean, n_resamples=B, seed=5)
    low, high = _scipy_ci((x,), np.mean)
    assert est.value == pytest.approx(x.mean())
    assert est.low == pytest.approx(low, abs=0.02)
    assert est.high == pytest.approx(high, abs=0.02)
    # and not something else: the interval is about 2 * 1.96 * sd / sqrt(n) wide
    assert est.high - est.low == pytest.approx(2 * 1.96 * x.std() / np.sqrt(30), rel=0.1)


def test_median_ci_matches_scipy():
    x = np.random.default_rng(2).exponential(1.0, 41)
    est = median_ci(x, n_resamples=B, seed=5)
    low, high = _scipy_ci((x,), np.median)
    assert est.value == np.median(x)
    gap = np.diff(np.sort(x)).max()
    assert abs(est.low - low) <= gap and abs(est.high - high) <= gap
    assert est.low < np.median(x) < est.high


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 8, 11, 16, 33])
def test_iqm_matches_trim_mean(n):
    x = np.random.default_rng(n).standard_cauchy(n)
    assert iqm(x) == pytest.approx(sps.trim_mean(x, 0.25), rel=1e-12)


def test_iqm_axis_and_hand_value():
    x = np.random.default_rng(0).normal(size=(6, 9))
    np.testing.assert_allclose(iqm(x, axis=1), sps.trim_mean(x, 0.25, axis=1), rtol=1e-12)
    np.testing.assert_allclose(iqm(x, axis=0), sps.trim_mean(x, 0.25, axis=0), rtol=1e-12)
    # Pooled over runs x tasks: [1, 2, 3, 4, 5, 100] -> cut one each end -> mean(2, 3, 4, 5).
    assert pooled_iqm(np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 100.0]])) == 3.5
    assert pooled_mean(np.array([[1.0, 2.0], [3.0, 6.0]])) == 3.0


def test_iqm_ci_matches_scipy():
    x = np.random.default_rng(3).normal(0.0, 1.0, 40)
    est = iqm_ci(x, n_resamples=B, seed=9)
    low, high = _scipy_ci((x,), lambda a, axis: sps.trim_mean(a, 0.25, axis=axis))
    assert est.low == pytest.approx(low, abs=0.03)
    assert est.high == pytest.approx(high, abs=0.03)


def _pooled_trim_mean(*samples, axis=-1):
    return sps.trim_mean(np.concatenate(samples, axis=axis), 0.25, axis=axis)


def test_stratified_bootstrap_matches_scipy_multisample():
    # scipy's bootstrap of several independent samples resamples each one on its own: exactly a
    # bootstrap stratified by task.
    rng = np.random.default_rng(4)
    scores = rng.normal(loc=[0.0, 1.0, 3.0], scale=[0.5, 1.0, 2.0], size=(10, 3))
    est = stratified_bootstrap_ci(scores, n_resamples=B, seed=11)
    low, high = _scipy_ci(tuple(scores.T), _pooled_trim_mean)
    assert est.value == pytest.approx(sps.trim_mean(scores.ravel(), 0.25))
    assert est.low == pytest.approx(low, abs=0.03)
    assert est.high == pytest.approx(high, abs=0.03)


def test_stratified_keeps_every_task_weight():
    # Runs are constant within each task: every stratified resample equals the data, so the
    # interval collapses. A plain bootstrap over pooled runs would not.
    scores = np.tile(np.array([0.0, 1.0, 5.0, 9.0]), (8, 1))
    est = stratified_bootstrap_ci(scores, statistic=pooled_mean, n_resamples=500)
    assert est.low == est.high == est.value == 3.75
    pooled = bootstrap_ci(scores.ravel(), np.mean, n_resamples=500)
    assert pooled.high - pooled.low > 0.5


def test_stratified_deterministic_and_validated():
    scores = np.random.default_rng(5).normal(size=(7, 4))
    a = stratified_bootstrap_ci(scores, n_resamples=3000, seed=3, batch=256)
    b = stratified_bootstrap_ci(scores, n_resamples=3000, seed=3, batch=256)
    assert a == b
    with pytest.raises(ValueError, match="scores"):
        stratified_bootstrap_ci(np.zeros(5))
    with pytest.raises(ValueError, match="n_resamples"):
        stratified_bootstrap_ci(scores, n_resamples=0)
    with pytest.raises(ValueError, match="empty"):
        iqm(np.array([]))


def test_probability_of_improvement_by_hand():
    from asrn.stats import probability_of_improvement

    # Pairs (x, y): 3 > 1, 3 > 2, 3 = 3; 1 < 2, 1 = 1, 1 < 3 -> (3 + 0.5 * 2) / 6
    est = probability_of_improvement(np.array([3.0, 1.0]), np.array([1.0, 2.0, 3.0]), n_resamples=200)
    assert est.value == pytest.approx((2 + 0.5 * 2) / 6)
    assert 0.0 <= est.low <= est.value <= est.high <= 1.0
    same = probability_of_improvement(np.arange(10.0), np.arange(10.0), n_resamples=500)
    assert same.value == 0.5 and same.low < 0.5 < same.high
    assert probability_of_improvement(np.ones(5) * 2, np.ones(5), n_resamples=50).value == 1.0
    with pytest.raises(ValueError, match="finite"):
        probability_of_improvement(np.array([np.nan]), np.array([1.0]))


def test_detectable_difference():
    from asrn.stats import detectable_difference

    # (1.95996 + 0.84162) * sqrt(2 / 10) = 1.2529
    assert detectable_difference(1.0, 10) == pytest.approx(1.2529, abs=1e-3)
    assert detectable_difference(2.0, 10) == pytest.approx(2 * 1.2529, abs=2e-3)


def test_format_estimate_is_the_one_text_form_of_an_interval():
    from asrn.stats import Estimate, format_estimate

    assert format_estimate({"value": 0.5, "low": 0.25, "high": 0.875}) == "0.50 [0.25, 0.88]"
    assert format_estimate(Estimate(128.04, 95.0, 164.0, "iqm"), 1) == "128.0 [95.0, 164.0]"
    assert format_estimate({"value": float("nan"), "low": None, "high": 1.0}, 3) == "n/a [n/a, 1.000]"
