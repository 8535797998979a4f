"""Paired statistics, multiplicity, power, and the across-task aggregates, against textbook values,
scipy, and direct computations written out here."""

from __future__ import annotations

import itertools
import math
from statistics import NormalDist

import numpy as np
import pytest
from scipy import stats as sps

from asrn.stats import (
    aggregate_iqm,
    aggregate_probability_of_improvement,
    holm_adjust,
    iqm,
    mcnemar_test,
    newcombe_paired_difference,
    paired_detectable_difference,
    paired_permutation_test,
    paired_probability_of_improvement,
    paired_share_at_least,
    paired_success_power,
    performance_profile,
    pooled_iqm,
    probability_of_improvement,
    share_at_least,
    sign_test,
    stratified_bootstrap_ci,
)


def table(a: int, b: int, c: int, d: int) -> tuple[np.ndarray, np.ndarray]:
    """Paired successes with ``a`` pairs both succeeding, ``b`` only x, ``c`` only y, ``d`` neither."""
    x = np.r_[np.ones(a + b, bool), np.zeros(c + d, bool)]
    y = np.r_[np.ones(a, bool), np.zeros(b, bool), np.ones(c, bool), np.zeros(d, bool)]
    return x, y


# -- paired probability of improvement ------------------------------------------------------------


def test_paired_poi_counts_wins_and_half_ties():
    x = np.array([1.0, 2.0, 3.0, 0.5, 7.0])
    y = np.array([1.0, 1.0, 4.0, 0.5, 2.0])
    # wins at 1 and 4, ties at 0 and 3, a loss at 2: (2 + 2 / 2) / 5
    assert paired_probability_of_improvement(x, y).value == pytest.approx(3 / 5)
    assert paired_probability_of_improvement(y, x).value == pytest.approx(2 / 5)


@pytest.mark.parametrize("n", [1, 7, 200])
def test_paired_poi_of_identical_columns_is_exactly_half(n):
    x = np.random.default_rng(n).normal(size=n)
    est = paired_probability_of_improvement(x, x.copy())
    assert (est.value, est.low, est.high) == (0.5, 0.5, 0.5)
    # The unpaired statistic of the same columns is not pinned there: its interval spans the spread.
    if n > 1:
        unpaired = probability_of_improvement(x, x.copy())
        assert unpaired.value == pytest.approx(0.5) and unpaired.high - unpaired.low > 0.05


def test_paired_poi_bootstrap_is_over_pairs_and_matches_a_direct_loop_and_scipy():
    rng = np.random.default_rng(4)
    base = rng.normal(size=60)
    x, y = base + rng.normal(0.3, 0.5, 60), base
    est = paired_probability_of_improvement(x, y, n_resamples=3000, seed=9, batch=700)
    draws = np.random.default_rng(9).integers(0, 60, size=(3000, 60))
    direct = [np.mean([(x[i] > y[i]) + 0.5 * (x[i] == y[i]) for i in row]) for row in draws]
    assert est.low == pytest.approx(np.quantile(direct, 0.025), abs=1e-12)
    assert est.high == pytest.approx(np.quantile(direct, 0.975), abs=1e-12)
    ref = sps.bootstrap(
        (x, y),
        lambda a, b, axis=-1: (a > b).mean(axis=axis) + 0.5 * (a == b).mean(axis=axis),
        paired=True,
        vectorized=True,
        n_resamples=20000,
        method="percentile",
        random_state=1,
    ).confidence_interval
    big = paired_probability_of_improvement(x, y, n_resamples=20000, seed=2)
    assert big.low == pytest.approx(ref.low, abs=0.02) and big.high == pytest.approx(ref.high, abs=0.02)


def test_paired_poi_refuses_unpaired_shapes():
    with pytest.raises(ValueError, match="pairs"):
        paired_probability_of_improvement(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="finite"):
        paired_probability_of_improvement(np.array([np.nan]), np.zeros(1))


# -- Newcombe's paired interval -------------------------------------------------------------------


def test_newcombe_textbook_value_cavo():
    # Fagerland, Lydersen and Laake, "Statistical Analysis of Contingency Tables" (2017), ch. 8:
    # complete response before and after consolidation therapy (Cavo et al. 2012), the table
    # [[59, 6], [16, 80]]: estimate -0.0621, Newcombe square-and-add 95% CI -0.1186 to -0.0046.
    est = newcombe_paired_difference(*table(59, 6, 16, 80))
    assert est.value == pytest.approx(-10 / 161)
    assert round(est.low, 4) == -0.1186 and round(est.high, 4) == -0.0046


def _newcombe_by_hand(a, b, c, d, conf=0.95):
    n = a + b + c + d
    p1, p2 = (a + b) / n, (a + c) / n
    w1 = sps.binomtest(a + b, n).proportion_ci(conf, method="wilson")
    w2 = sps.binomtest(a + c, n).proportion_ci(conf, method="wilson")
    e, f, g, h = a + b, c + d, a + c, b + d
    if min(e, f, g, h) == 0:
        phi = 0.0
    else:
        ad_bc = a * d - b * c
        corrected = ad_bc - n / 2 if ad_bc > n / 2 else (0 if ad_bc >= 0 else ad_bc)
        phi = corrected / math.sqrt(e * f * g * h)
    lo = p1 - p2 - math.sqrt((p1 - w1.low) ** 2 - 2 * phi * (p1 - w1.low) * (w2.high - p2) + (w2.high - p2) ** 2)
    hi = p1 - p2 + math.sqrt((w1.high - p1) ** 2 - 2 * phi * (w1.high - p1) * (p2 - w2.low) + (p2 - w2.low) ** 2)
    return p1 - p2, lo, hi


@pytest.mark.parametrize(
    "cells", [(10, 15, 5, 20), (0, 3, 1, 0), (40, 0, 2, 8), (12, 7, 7, 30), (3, 0, 9, 1), (5, 5, 5, 5)]
)
@pytest.mark.parametrize("conf", [0.9, 0.95])
def test_newcombe_matches_the_formula_written_out(cells, conf):
    est = newcombe_paired_difference(*table(*cells), confidence=conf)
    value, lo, hi = _newcombe_by_hand(*cells, conf)
    assert est.value == pytest.approx(value, abs=1e-12)
    assert est.low == pytest.approx(max(-1.0, lo), abs=1e-9) and est.high == pytest.approx(min(1.0, hi), abs=1e-9)


@pytest.mark.parametrize("cells", [(150, 0, 0, 50), (200, 0, 0, 0), (0, 0, 0, 30)])
def test_newcombe_does_not_collapse_without_discordant_pairs(cells):
    x, y = table(*cells)
    est = newcombe_paired_difference(x, y)
    assert est.value == 0.0 and est.low < -0.005 and est.high > 0.005
    # The percentile bootstrap of the paired difference does collapse there.
    d = x.astype(float) - y.astype(float)
    draws = d[np.random.default_rng(0).integers(0, d.size, size=(2000, d.size))].mean(axis=1)
    assert np.quantile(draws, [0.025, 0.975]).tolist() == [0.0, 0.0]


def test_newcombe_is_antisymmetric_and_takes_0_1_numbers():
    x, y = table(12, 7, 3, 30)
    fwd, back = newcombe_paired_difference(x, y), newcombe_paired_difference(y, x)
    assert back.value == pytest.approx(-fwd.value)
    assert back.low == pytest.approx(-fwd.high) and back.high == pytest.approx(-fwd.low)
    assert newcombe_paired_difference(x.astype(float), y.astype(int)) == fwd
    with pytest.raises(ValueError, match="successes"):
        newcombe_paired_difference(np.array([0.5, 1.0]), np.array([1, 0]))


def test_newcombe_covers_about_95_percent():
    # 3000 tables of 80 pairs with P(only x) = 0.12, P(only y) = 0.05: true difference 0.07.
    rng = np.random.default_rng(11)
    cells = rng.multinomial(80, [0.5, 0.12, 0.05, 0.33], size=3000)
    hits = 0
    for a, b, c, d in cells:
        est = newcombe_paired_difference(*table(a, b, c, d))
        hits += est.low <= 0.07 <= est.high
    assert 0.93 <= hits / 3000 <= 0.975


# -- McNemar, the sign test -----------------------------------------------------------------------


def test_mcnemar_textbook_values():
    # Fagerland, Lydersen and Laake (2013), BMC Med Res Methodol 13:91: airway hyper-responsiveness
    # before and after stem cell transplantation (Bentur et al. 2009), b = 1, c = 7:
    # exact conditional p = 0.070, mid-p = 0.039 (here exactly 18/256 and 10/256).
    x, y = table(1, 1, 7, 12)
    assert mcnemar_test(x, y) == pytest.approx(18 / 256, rel=1e-12)
    assert mcnemar_test(x, y, mid_p=True) == pytest.approx(10 / 256, rel=1e-12)
    # Cavo et al. (2012), b = 6, c = 16, the same book: exact conditional 0.052, mid-p 0.035.
    x, y = table(59, 6, 16, 80)
    assert round(mcnemar_test(x, y), 3) == 0.052 and round(mcnemar_test(x, y, mid_p=True), 3) == 0.035


@pytest.mark.parametrize(("b", "c"), [(0, 1), (3, 3), (2, 9), (40, 61), (4000, 4150), (0, 30), (180, 160)])
def test_mcnemar_is_the_exact_binomial_test_on_the_discordant_pairs(b, c):
    x, y = table(17, b, c, 5)
    ref = sps.binomtest(b, b + c, 0.5).pvalue
    assert mcnemar_test(x, y) == pytest.approx(ref, rel=1e-9, abs=1e-300)
    k = min(b, c)
    mid = 2 * (sps.binom.cdf(k, b + c, 0.5) - 0.5 * sps.binom.pmf(k, b + c, 0.5))
    assert mcnemar_test(x, y, mid_p=True) == pytest.approx(min(1.0, mid), rel=1e-9, abs=1e-300)
    assert mcnemar_test(x, y, mid_p=True) <= mcnemar_test(x, y)


def test_mcnemar_without_discordant_pairs_is_1():
    assert mcnemar_test(*table(20, 0, 0, 9)) == 1.0 and mcnemar_test(*table(20, 0, 0, 9), mid_p=True) == 1.0


def test_sign_test_drops_ties_and_is_mcnemar_on_successes():
    rng = np.random.default_rng(2)
    x = rng.integers(0, 4, 90).astype(float)
    y = rng.integers(0, 4, 90).astype(float)
    wins, losses = int(np.sum(x > y)), int(np.sum(x < y))
    assert sign_test(x, y) == pytest.approx(sps.binomtest(wins, wins + losses).pvalue, rel=1e-9)
    xs, ys = table(30, 12, 4, 10)
    assert sign_test(xs.astype(float), ys.astype(float)) == mcnemar_test(xs, ys)
    assert sign_test(x, x) == 1.0


# -- the paired permutation test -----------------------------------------------------------------


@pytest.mark.parametrize("n", [5, 9, 12])
def test_permutation_test_enumerates_small_samples_exactly_as_scipy(n):
    rng = np.random.default_rng(n)
    x, y = rng.normal(0.4, 1, n), rng.normal(0, 1, n)
    ref = sps.permutation_test(
        (x, y), lambda a, b, axis=-1: np.mean(a - b, axis=axis), permutation_type="samples", n_resamples=np.inf
    ).pvalue
    assert paired_permutation_test(x, y) == pytest.approx(ref, abs=1e-12)
    # Written out: all 2^n flips of the differences.
    d = x - y
    flips = [abs(np.mean(np.array(s) * d)) >= abs(d.mean()) - 1e-12 for s in itertools.product((-1, 1), repeat=n)]
    assert paired_permutation_test(x, y) == pytest.approx(np.mean(flips))


def test_permutation_test_with_random_flips():
    rng = np.random.default_rng(3)
    base = rng.normal(size=400)
    x = base + rng.normal(0.0, 0.3, 400)
    p_null = paired_permutation_test(x, base, n_resamples=4000, seed=1)
    d = x - base
    z = abs(d.mean()) / (d.std(ddof=1) / 20)
    assert p_null == pytest.approx(2 * (1 - NormalDist().cdf(z)), abs=0.03)  # the z test's p, large n
    shifted = paired_permutation_test(x + 0.2, base, n_resamples=4000, seed=1)
    assert shifted == 1 / 4001  # no flip comes near: the smallest p a Monte Carlo test gives
    assert paired_permutation_test(x, x.copy()) == 1.0
    assert paired_permutation_test(x, base, n_resamples=999, seed=2, batch=100) == paired_permutation_test(
        x, base, n_resamples=999, seed=2, batch=999
    )


# -- Holm -----------------------------------------------------------------------------------------


def test_holm_worked_example():
    # Sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1: 0.02, 0.03, 0.06, 0.04 -> made monotone 0.06.
    got = holm_adjust(np.array([0.01, 0.04, 0.03, 0.005]))
    assert got == pytest.approx([0.03, 0.06, 0.06, 0.02])


def test_holm_matches_its_definition_and_rejects_what_the_step_down_rejects():
    rng = np.random.default_rng(5)
    for m in (1, 2, 5, 12):
        p = rng.uniform(0, 0.2, m) ** 2
        adj = holm_adjust(p)
        order = np.argsort(p)
        for rank, i in enumerate(order):
            want = max(min(1.0, (m - j) * p[order[j]]) for j in range(rank + 1))
            assert adj[i] == pytest.approx(want)
        # The step-down procedure: reject the sorted hypotheses while p_(i) <= alpha / (m - i + 1).
        alpha, rejected = 0.05, set()
        for rank, i in enumerate(order):
            if p[i] > alpha / (m - rank):
                break
            rejected.add(int(i))
        assert rejected == {int(i) for i in np.flatnonzero(adj <= alpha)}
    assert holm_adjust(np.array([])).size == 0
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        holm_adjust(np.array([0.2, 1.5]))


# -- power and the detectable difference ----------------------------------------------------------


def test_power_inverts_connors_sample_size_formula():
    # Connor (1987): pairs needed for power 1 - beta at difference delta, discordance psi.
    za, zb = NormalDist().inv_cdf(0.975), NormalDist().inv_cdf(0.9)
    for delta, psi in ((0.1, 0.3), (0.05, 0.1), (0.2, 0.25)):
        n_real = (za * math.sqrt(psi) + zb * math.sqrt(psi - delta**2)) ** 2 / delta**2
        n = math.ceil(n_real)
        x, y = table(n, 0, 0, 0)  # only the count of pairs is read when discordance is given
        assert paired_success_power(x, y, delta, discordance=psi) >= 0.9
        x, y = table(n - 1, 0, 0, 0)
        assert paired_success_power(x, y, delta, discordance=psi) < 0.9 or n_real == n
        # At the real-valued n the formula's two sides meet: detectable difference = delta.
        assert math.isclose(
            math.sqrt(psi) * (za * math.sqrt(n_real) + zb * math.sqrt(n_real - za**2 + zb**2)) / (n_real + zb**2),
            delta,
            rel_tol=1e-9,
        )


def test_detectable_difference_is_where_power_reaches_its_target():
    x, y = table(100, 30, 10, 60)  # 200 pairs, discordance 0.2
    delta = paired_detectable_difference(x, y, power=0.8)
    assert paired_success_power(x, y, delta) == pytest.approx(0.8, abs=1e-9)
    assert paired_success_power(x, y, 0.9 * delta) < 0.8 < paired_success_power(x, y, 1.1 * delta)
    assert paired_detectable_difference(x, y, power=0.9) > delta
    assert math.isnan(paired_detectable_difference(*table(50, 0, 0, 50)))
    assert math.isnan(paired_success_power(*table(50, 0, 0, 50), 0.0))
    with pytest.raises(ValueError, match="discordance"):
        paired_success_power(x, y, 0.3)


def test_power_agrees_with_a_simulated_mcnemar_test():
    # 300 pairs, P(only x) = 0.15, P(only y) = 0.07; the normal-approximation test on each table.
    rng = np.random.default_rng(8)
    n, p10, p01 = 300, 0.15, 0.07
    cells = rng.multinomial(n, [0.5, p10, p01, 1 - 0.5 - p10 - p01], size=4000)
    b, c = cells[:, 1], cells[:, 2]
    rejected = np.abs(b - c) / np.sqrt(b + c) > NormalDist().inv_cdf(0.975)
    predicted = paired_success_power(*table(n, 0, 0, 0), p10 - p01, discordance=p10 + p01)
    assert abs(rejected.mean() - predicted) < 0.03


# -- a saturated score ----------------------------------------------------------------------------


def test_share_at_least_and_the_paired_share_beside_saturated_iqms():
    x = np.r_[np.ones(170), np.full(20, 0.995), np.full(10, 0.6)]  # 190 of 200 reach 0.99
    y = np.r_[np.ones(150), np.full(20, 0.98), np.full(20, 0.995), np.full(10, 0.6)]
    assert share_at_least(x, 0.99).value == 190 / 200 and share_at_least(y, 0.99).value == 170 / 200
    res = paired_share_at_least(x, y, 0.99, n_resamples=2000)
    assert res.x_iqm.value == 1.0 and res.y_iqm.value == 1.0  # both IQMs saturated
    assert res.difference.value == pytest.approx(0.1)
    # pairs: 150 both, x only at positions 150-169 (y 0.98 there), 170-189 both (0.995 vs 0.995)...
    xs, ys = x >= 0.99, y >= 0.99
    assert res.p_value == mcnemar_test(xs, ys) and res.difference == newcombe_paired_difference(xs, ys)
    assert res.p_value < 0.001 and res.difference.low > 0
    assert set(res.to_dict()) == {"threshold", "p_value", "x", "y", "difference", "x_iqm", "y_iqm"}


# -- across tasks ---------------------------------------------------------------------------------


def _task_data(seed=0, runs=12, tasks=4):
    rng = np.random.default_rng(seed)
    base = rng.normal(size=(runs, tasks)) + np.arange(tasks)
    return base + rng.normal(0.2, 0.4, size=(runs, tasks)), base


def test_aggregate_iqm_is_the_stratified_bootstrap_of_the_pooled_iqm():
    x, _ = _task_data()
    est = aggregate_iqm(x, n_resamples=2000, seed=3)
    assert est == stratified_bootstrap_ci(x, pooled_iqm, n_resamples=2000, seed=3)
    assert est.value == pytest.approx(sps.trim_mean(x.reshape(-1), 0.25))
    draws = np.random.default_rng(3).integers(0, 12, size=(2000, 12, 4))
    direct = [iqm(np.concatenate([x[d[:, t], t] for t in range(4)])) for d in draws]
    assert est.low == pytest.approx(np.quantile(direct, 0.025)) and est.high == pytest.approx(
        np.quantile(direct, 0.975)
    )


def test_stratified_draws_do_not_depend_on_the_batch():
    x, _ = _task_data(1)
    assert stratified_bootstrap_ci(x, n_resamples=900, seed=4, batch=900) == stratified_bootstrap_ci(
        x, n_resamples=900, seed=4, batch=77
    )


def test_aggregate_poi_is_the_mean_of_per_task_paired_pois():
    x, y = _task_data(2)
    est = aggregate_probability_of_improvement(x, y, n_resamples=1500, seed=6, batch=400)
    per_task = [np.mean([(x[i, t] > y[i, t]) + 0.5 * (x[i, t] == y[i, t]) for i in range(12)]) for t in range(4)]
    assert est.value == pytest.approx(np.mean(per_task))
    assert est.value == pytest.approx(
        np.mean([paired_probability_of_improvement(x[:, t], y[:, t]).value for t in range(4)])
    )
    draws = np.random.default_rng(6).integers(0, 12, size=(1500, 12, 4))
    direct = [
        np.mean([np.mean([(x[i, t] > y[i, t]) + 0.5 * (x[i, t] == y[i, t]) for i in d[:, t]]) for t in range(4)])
        for d in draws
    ]
    assert est.low == pytest.approx(np.quantile(direct, 0.025)) and est.high == pytest.approx(
        np.quantile(direct, 0.975)
    )


def test_aggregate_poi_of_identical_conditions_is_exactly_half_and_shapes_must_pair():
    x, _ = _task_data(3)
    est = aggregate_probability_of_improvement(x, x.copy(), n_resamples=500)
    assert (est.value, est.low, est.high) == (0.5, 0.5, 0.5)
    with pytest.raises(ValueError, match="one shape"):
        aggregate_probability_of_improvement(x, x[:-1])


def test_performance_profile_counts_runs_above_tau_with_stratified_bands():
    x, _ = _task_data(4)
    taus = np.linspace(-1, 5, 13)
    prof = performance_profile(x, taus, n_resamples=800, seed=2, batch=300)
    for j, tau in enumerate(taus):
        assert prof.value[j] == pytest.approx(np.mean(x.reshape(-1) > tau))
    assert np.all(np.diff(prof.value) <= 0) and np.all(prof.low <= prof.high)
    draws = np.random.default_rng(2).integers(0, 12, size=(800, 12, 4))
    for j in (0, 5, 9):
        direct = [np.mean(np.concatenate([x[d[:, t], t] for t in range(4)]) > taus[j]) for d in draws]
        assert prof.low[j] == pytest.approx(np.quantile(direct, 0.025))
        assert prof.high[j] == pytest.approx(np.quantile(direct, 0.975))
    # A score equal to tau is not above it.
    flat = performance_profile(np.ones((3, 2)), np.array([0.5, 1.0]), n_resamples=50)
    assert flat.value.tolist() == [1.0, 0.0]
    assert set(prof.to_dict()) == {"taus", "value", "low", "high", "method"}


def test_across_task_statistics_refuse_bad_input():
    with pytest.raises(ValueError, match="runs, tasks"):
        aggregate_iqm(np.zeros(5))
    with pytest.raises(ValueError, match="finite"):
        performance_profile(np.array([[np.inf]]), np.array([0.0]))
    with pytest.raises(ValueError, match="taus"):
        performance_profile(np.zeros((2, 2)), np.array([]))


def test_paired_counts_cover_every_cell():
    for cells in itertools.product((0, 2), repeat=4):
        if sum(cells):
            x, y = table(*cells)
            est = newcombe_paired_difference(x, y)
            assert est.low <= est.value <= est.high and -1 <= est.low and est.high <= 1
