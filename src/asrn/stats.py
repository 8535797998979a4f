"""Statistics over agents and seeds, shared by every report.

Intervals are two-sided at ``confidence`` (default 95%). Bootstrap resampling takes an explicit
seed, so a report's intervals are reproducible.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from asrn._validate import check_int, check_real


@dataclass(frozen=True)
class Estimate:
    """A point estimate with its confidence interval."""

    value: float
    low: float
    high: float
    method: str

    def to_dict(self) -> dict[str, float | str]:
        return {"value": self.value, "low": self.low, "high": self.high, "method": self.method}


def format_estimate(e: Estimate | Mapping[str, Any], digits: int = 2) -> str:
    """``value [low, high]`` of an estimate (or its ``to_dict``), each to ``digits`` decimals; a value
    that is missing or not finite shows as ``n/a``. The one text form every report prints."""
    d = e.to_dict() if isinstance(e, Estimate) else e

    def one(x: Any) -> str:
        return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"

    return f"{one(d['value'])} [{one(d['low'])}, {one(d['high'])}]"


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> Estimate:
    """Wilson score interval for a binomial fraction ``successes / n``; always ``low <= value <= high``
    (at 0 of n ``low`` is exactly 0, at n of n ``high`` is exactly 1)."""
    n = check_int("n", n, minimum=1)
    successes = check_int("successes", successes, minimum=0)
    if successes > n:
        raise ValueError(f"successes must be <= n ({n}), got {successes}")
    confidence = check_real("confidence", confidence, low=0.0, high=1.0, low_open=True, high_open=True)
    from statistics import NormalDist

    z = NormalDist().inv_cdf(0.5 + confidence / 2)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # At 0 (or n) of n the exact bound is the value itself; rounding of centre - half can leave it a
    # hair on the wrong side (2e-19 > 0): clamp so that low <= value <= high always holds.
    low = min(p, max(0.0, float(centre - half)))
    high = max(p, min(1.0, float(centre + half)))
    return Estimate(p, low, high, "wilson")


def bootstrap_ci(
    x: np.ndarray,
    statistic: Callable[[np.ndarray], np.ndarray] = np.mean,
    confidence: float = 0.95,
    n_resamples: int = 10000,
    seed: int = 0,
) -> Estimate:
    """Percentile bootstrap interval of ``statistic`` over the first axis of ``x``.

    ``statistic`` must accept an ``axis`` keyword (like ``np.mean``) so that all resamples are
    evaluated in one call.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1 or x.size == 0:
        raise ValueError(f"x must be a non-empty 1-D array, got shape {x.shape}")
    n_resamples = check_int("n_resamples", n_resamples, minimum=1)
    confidence = check_real("confidence", confidence, low=0.0, high=1.0, low_open=True, high_open=True)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, x.size, size=(n_resamples, x.size))
    stats = statistic(x[idx], axis=1)
    tail = (1 - confidence) / 2
    low, high = np.quantile(stats, [tail, 1 - tail])
    return Estimate(float(statistic(x)), float(low), float(high), "bootstrap-percentile")


def median_ci(x: np.ndarray, confidence: float = 0.95, n_resamples: int = 10000, seed: int = 0) -> Estimate:
    """Percentile bootstrap interval of the median."""
    est = bootstrap_ci(x, np.median, confidence=confidence, n_resamples=n_resamples, seed=seed)
    return Estimate(est.value, est.low, est.high, "bootstrap-percentile-median")


def iqm(x: np.ndarray, axis: int | None = None) -> np.ndarray | float:
    """Interquartile mean: the mean of the middle half of the values along ``axis``.

    With ``n`` values, ``floor(n / 4)`` are cut from each end after sorting (the convention of
    ``scipy.stats.trim_mean(x, 0.25)``, which rliable uses). ``axis=None`` pools every value.
    Robust to outlying runs like the median, yet uses half the data rather than one point
    (Agarwal et al., 2021).
    """
    a = np.asarray(x, dtype=np.float64)
    if axis is None:
        a, axis = a.reshape(-1), 0
    n = a.shape[axis]
    if n == 0:
        raise ValueError("iqm of an empty array")
    cut = int(0.25 * n)
    s = np.sort(a, axis=axis)
    middle = np.take(s, np.arange(cut, n - cut), axis=axis)
    out = middle.mean(axis=axis)
    return float(out) if np.ndim(out) == 0 else out


def iqm_ci(x: np.ndarray, confidence: float = 0.95, n_resamples: int = 10000, seed: int = 0) -> Estimate:
    """Percentile bootstrap interval of the interquartile mean of a 1-D sample."""
    est = bootstrap_ci(x, iqm, confidence=confidence, n_resamples=n_resamples, seed=seed)
    return Estimate(est.value, est.low, est.high, "bootstrap-percentile-iqm")


def pooled_iqm(scores: np.ndarray) -> np.ndarray | float:
    """IQM of all runs of all tasks pooled: ``scores`` of shape ``(..., runs, tasks)``."""
    s = np.asarray(scores, dtype=np.float64)
    return iqm(s.reshape(*s.shape[:-2], -1), axis=-1)


def pooled_mean(scores: np.ndarray) -> np.ndarray | float:
    """Mean over runs and tasks: ``scores`` of shape ``(..., runs, tasks)``."""
    out = np.asarray(scores, dtype=np.float64).mean(axis=(-2, -1))
    return float(out) if np.ndim(out) == 0 else out


def _stratified_indices(runs: int, tasks: int, n_resamples: int, batch: int, seed: int):
    """``(start, idx)`` batches of a task-stratified bootstrap: ``idx[j, i, t]`` is the run of task
    ``t`` drawn as the ``i``-th run of resample ``start + j``; every task's runs are drawn from its own
    runs only. Batched so that memory stays at ``batch * runs * tasks`` values whatever
    ``n_resamples`` is; the draws depend on ``seed`` only, not on ``batch``'s split of a resample."""
    rng = np.random.default_rng(seed)
    for start in range(0, n_resamples, batch):
        m = min(batch, n_resamples - start)
        yield start, rng.integers(0, runs, size=(m, runs, tasks))


def stratified_bootstrap_ci(
    scores: np.ndarray,
    statistic: Callable[[np.ndarray], np.ndarray | float] = pooled_iqm,
    confidence: float = 0.95,
    n_resamples: int = 10000,
    seed: int = 0,
    batch: int = 1000,
) -> Estimate:
    """Stratified-bootstrap percentile interval of an aggregate over tasks, as in rliable.

    ``scores`` has shape ``(runs, tasks)`` (one column per task: a cell of a sweep, a game).
    Each resample draws, for every task independently, ``runs`` runs with replacement from that
    task's own runs (the strata are the tasks, so every task keeps its weight), then evaluates
    ``statistic`` on the resampled ``(runs, tasks)`` array. ``statistic`` receives a stack of
    shape ``(batch, runs, tasks)`` and returns one value per resample (default :func:`pooled_iqm`,
    the interquartile mean of the pooled scores; see Agarwal et al., 2021, "Deep reinforcement
    learning at the edge of the statistical precipice").
    """
    s = np.asarray(scores, dtype=np.float64)
    if s.ndim != 2 or s.size == 0:
        raise ValueError(f"scores must be a non-empty (runs, tasks) array, got shape {s.shape}")
    n_resamples = check_int("n_resamples", n_resamples, minimum=1)
    batch = check_int("batch", batch, minimum=1)
    confidence = check_real("confidence", confidence, low=0.0, high=1.0, low_open=True, high_open=True)
    runs, tasks = s.shape
    cols = np.arange(tasks)
    stats = np.empty(n_resamples)
    for start, idx in _stratified_indices(runs, tasks, n_resamples, batch, seed):
        stats[start : start + idx.shape[0]] = statistic(s[idx, cols])
    tail = (1 - confidence) / 2
    low, high = np.quantile(stats, [tail, 1 - tail])
    return Estimate(float(statistic(s[None])[0]), float(low), float(high), "stratified-bootstrap-percentile")


def _improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``P(X > Y) + P(X = Y) / 2`` for the last axes of ``x`` (..., n) and ``y`` (..., m)."""
    diff = x[..., :, None] - y[..., None, :]
    return ((diff > 0).mean(axis=(-2, -1)) + 0.5 * (diff == 0).mean(axis=(-2, -1))).astype(np.float64)


def probability_of_improvement(
    x: np.ndarray,
    y: np.ndarray,
    confidence: float = 0.95,
    n_resamples: int = 10000,
    seed: int = 0,
    batch: int = 1000,
) -> Estimate:
    """Probability that a run of ``x`` scores higher than a run of ``y``, with its interval.

    ``P(X > Y) + P(X = Y) / 2`` over every pair of runs (the Mann-Whitney U statistic divided by
    ``n m``), as in rliable (Agarwal et al., 2021) for one task. 0.5 means no difference; the
    interval is a percentile bootstrap that resamples the runs of ``x`` and of ``y`` independently
    (a stratified bootstrap with the two algorithms as strata).
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.ndim != 1 or y.ndim != 1 or x.size == 0 or y.size == 0:
        raise ValueError(f"x and y must be non-empty 1-D arrays, got shapes {x.shape} and {y.shape}")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError("x and y must be finite")
    n_resamples = check_int("n_resamples", n_resamples, minimum=1)
    batch = check_int("batch", batch, minimum=1)
    confidence = check_real("confidence", confidence, low=0.0, high=1.0, low_open=True, high_open=True)
    rng = np.random.default_rng(seed)
    stats = np.empty(n_resamples)
    for start in range(0, n_resamples, batch):
        m = min(batch, n_resamples - start)
        xi = rng.integers(0, x.size, size=(m, x.size))
        yi = rng.integers(0, y.size, size=(m, y.size))
        stats[start : start + m] = _improvement(x[xi], y[yi])
    tail = (1 - confidence) / 2
    low, high = np.quantile(stats, [tail, 1 - tail])
    return Estimate(float(_improvement(x, y)), float(low), float(high), "stratified-bootstrap-percentile-poi")


def detectable_difference(sd: float, n: int, m: int | None = None, alpha: float = 0.05, power: float = 0.8) -> float:
    """The smallest true difference of means that a two-sided test at level ``alpha`` detects with
    probability ``power`` from ``n`` and ``m`` runs of standard deviation ``sd`` (normal approximation:
    ``(z_{1-alpha/2} + z_{power}) sd sqrt(1/n + 1/m)``)."""
    from statistics import NormalDist

    n = check_int("n", n, minimum=1)
    m = n if m is None else check_int("m", m, minimum=1)
    sd = check_real("sd", sd, low=0.0)
    z = NormalDist().inv_cdf(1 - alpha / 2) + NormalDist().inv_cdf(power)
    return float(z * sd * np.sqrt(1 / n + 1 / m))


# -- paired designs -------------------------------------------------------------------------------
# Two conditions run on the same seeds (the same agents, the same draws until they differ) give pairs
# (x_i, y_i); the statistics below use the pairing instead of treating the columns as independent.


def _pairs(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.ndim != 1 or x.shape != y.shape or x.size == 0:
        raise ValueError(
            f"x and y must be non-empty 1-D arrays of one length (pairs), got shapes {x.shape} and {y.shape}"
        )
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError("x and y must be finite")
    return x, y


def _successes(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two paired arrays of successes: booleans, or numbers that are all 0 or 1."""
    xs, ys = np.asarray(x), np.asarray(y)
    if xs.ndim != 1 or xs.shape != ys.shape or xs.size == 0:
        raise ValueError(
            f"x and y must be non-empty 1-D arrays of one length (pairs), got shapes {xs.shape} and {ys.shape}"
        )
    out = []
    for name, a in (("x", xs), ("y", ys)):
        if a.dtype != np.bool_:
            if not np.isin(a, (0, 1)).all():
                raise ValueError(f"{name} must hold successes: booleans, or numbers that are 0 or 1")
            a = a.astype(bool)
        out.append(a)
    return out[0], out[1]


def _paired_counts(x: np.ndarray, y: np.ndarray) -> tuple[int, int, int, int]:
    """``(a, b, c, d)``: pairs where both succeed, only x, only y, neither."""
    xs, ys = _successes(x, y)
    a = int(np.sum(xs & ys))
    b = int(np.sum(xs & ~ys))
    c = int(np.sum(~xs & ys))
    return a, b, c, xs.size - a - b - c


def _paired_improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``mean([x_i > y_i] + [x_i == y_i] / 2)`` over the last axis."""
    return ((x > y).mean(axis=-1) + 0.5 * (x == y).mean(axis=-1)).astype(np.float64)


def paired_probability_of_improvement(
    x: np.ndarray,
    y: np.ndarray,
    confidence: float = 0.95,
    n_resamples: int = 10000,
    seed: int = 0,
    batch: int = 1000,
) -> Estimate:
    """Probability that ``x`` beats ``y`` on the same seed, with a bootstrap interval over the pairs.

    ``x[i]`` and ``y[i]`` are one pair (two conditions run on seed ``i``). The value is the share of
    pairs with ``x_i > y_i``, ties counted half: exactly 0.5 when the two columns are identical (an
    unpaired :func:`probability_of_improvement` of two identical columns is 0.5 only in expectation,
    and its interval is as wide as the spread of the column). The interval is a percentile bootstrap
    that resamples whole pairs.
    """
    x, y = _pairs(x, y)
    n_resamples = check_int("n_resamples", n_resamples, minimum=1)
    batch = check_int("batch", batch, minimum=1)
    confidence = check_real("confidence", confidence, low=0.0, high=1.0, low_open=True, high_open=True)
    rng = np.random.default_rng(seed)
    stats = np.empty(n_resamples)
    for start in range(0, n_resamples, batch):
        m = min(batch, n_resamples - start)
        idx = rng.integers(0, x.size, size=(m, x.size))
        stats[start : start + m] = _paired_improvement(x[idx], y[idx])
    tail = (1 - confidence) / 2
    low, high = np.quantile(stats, [tail, 1 - tail])
    return Estimate(float(_paired_improvement(x, y)), float(low), float(high), "bootstrap-percentile-paired-poi")


def newcombe_paired_difference(x: np.ndarray, y: np.ndarray, confidence: float = 0.95) -> Estimate:
    """Difference of paired success rates ``P(x succeeds) - P(y succeeds)`` with Newcombe's interval.

    ``x[i]`` and ``y[i]`` are the successes (booleans, or 0/1) of one pair. The interval is method 10
    of Newcombe (1998, "Improved confidence intervals for the difference between binomial proportions
    based on paired data", Statistics in Medicine 17: 2635-2650), the "square-and-add" interval: the
    Wilson intervals ``[l1, u1]`` and ``[l2, u2]`` of the two margins ``p1`` and ``p2`` combined as
    ``p1 - p2 - sqrt((p1 - l1)^2 - 2 phi (p1 - l1)(u2 - p2) + (u2 - p2)^2)`` and
    ``p1 - p2 + sqrt((u1 - p1)^2 - 2 phi (u1 - p1)(p2 - l2) + (p2 - l2)^2)``, where ``phi`` is the
    correlation of the 2x2 table with Newcombe's correction of its numerator ``ad - bc``: less
    ``n / 2`` when above ``n / 2``, 0 between 0 and ``n / 2``, unchanged below 0 (``phi`` is 0 when a
    margin is empty). With no discordant pair the interval still has width (the margins' Wilson
    intervals do), unlike a bootstrap of the paired difference, which collapses to ``[0, 0]``.
    """
    confidence = check_real("confidence", confidence, low=0.0, high=1.0, low_open=True, high_open=True)
    a, b, c, d = _paired_counts(x, y)
    n = a + b + c + d
    p1, p2 = (a + b) / n, (a + c) / n
    w1 = wilson_interval(a + b, n, confidence)
    w2 = wilson_interval(a + c, n, confidence)
    margins = (a + b) * (c + d) * (a + c) * (b + d)
    phi = 0.0
    if margins > 0:
        num = a * d - b * c
        num = num - n / 2 if num > n / 2 else (0.0 if num >= 0 else num)
        phi = num / math.sqrt(margins)
    dl1, du1, dl2, du2 = p1 - w1.low, w1.high - p1, p2 - w2.low, w2.high - p2
    low = p1 - p2 - math.sqrt(max(0.0, dl1 * dl1 - 2 * phi * dl1 * du2 + du2 * du2))
    high = p1 - p2 + math.sqrt(max(0.0, du1 * du1 - 2 * phi * du1 * dl2 + dl2 * dl2))
    diff = p1 - p2
    return Estimate(diff, max(-1.0, min(diff, low)), min(1.0, max(diff, high)), "newcombe-paired")


def _binomial_half_tail(k: int, n: int) -> tuple[float, float]:
    """``(P(X <= k), P(X = k))`` for ``X ~ Binomial(n, 1/2)``, ``0 <= k <= n``.

    The probabilities ``C(n, j) / 2^n`` are built in logs from the ratios ``(n - j) / (j + 1)``, so
    that ``n`` in the millions neither overflows nor underflows before the sum."""
    j = np.arange(k, dtype=np.float64)
    logs = np.concatenate(([-n * math.log(2.0)], np.log((n - j) / (j + 1)))).cumsum()
    top = logs.max()
    return float(np.exp(top) * np.exp(logs - top).sum()), float(np.exp(logs[-1]))


def _two_sided_sign_p(b: int, c: int, mid_p: bool) -> float:
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    tail, at_k = _binomial_half_tail(k, n)
    p = 2 * (tail - at_k / 2) if mid_p else 2 * tail
    return float(min(1.0, p))


def mcnemar_test(x: np.ndarray, y: np.ndarray, mid_p: bool = False) -> float:
    """Two-sided p-value of McNemar's test that paired successes ``x`` and ``y`` are equally likely.

    Exact (conditional) form: among the ``b + c`` discordant pairs (``b``: only ``x`` succeeds,
    ``c``: only ``y``), ``b`` is ``Binomial(b + c, 1/2)`` under the null, and the p-value is
    ``min(1, 2 P(X <= min(b, c)))``. With ``mid_p`` it is the mid-p, ``2 (P(X < k) + P(X = k) / 2)``,
    less conservative (Fagerland, Lydersen and Laake 2013, BMC Medical Research Methodology 13: 91).
    No discordant pair gives 1.
    """
    _, b, c, _ = _paired_counts(x, y)
    return _two_sided_sign_p(b, c, bool(mid_p))


def sign_test(x: np.ndarray, y: np.ndarray, mid_p: bool = False) -> float:
    """Two-sided p-value of the paired sign test: pairs with ``x_i > y_i`` are as likely as pairs with
    ``x_i < y_i``.

    Ties are left out; the count of ``x_i > y_i`` among the rest is ``Binomial(n, 1/2)`` under the
    null (the exact test McNemar's is for successes, on any paired scores). It tests the null of
    :func:`paired_probability_of_improvement` = 0.5 without its ties, and assumes nothing about the
    scores' distribution.
    """
    x, y = _pairs(x, y)
    return _two_sided_sign_p(int(np.sum(x > y)), int(np.sum(x < y)), bool(mid_p))


def paired_permutation_test(
    x: np.ndarray, y: np.ndarray, n_resamples: int = 10000, seed: int = 0, batch: int = 1000
) -> float:
    """Two-sided p-value of the paired permutation (sign-flip) test that the mean of ``x - y`` is 0.

    Under the null each pair's difference is as likely to have either sign, so the observed mean
    difference is compared with the means of the differences under random sign flips: the p-value
    is the share of flips whose mean is at least as far from 0 as the observed one. With ``2^n <=
    n_resamples`` every one of the ``2^n`` flips is enumerated (exact); otherwise ``n_resamples``
    random flips (seed ``seed``) give ``(1 + hits) / (n_resamples + 1)``, which is never 0 and keeps
    the test valid (Phipson and Smyth 2010): its smallest value is ``1 / (n_resamples + 1)``.
    """
    x, y = _pairs(x, y)
    n_resamples = check_int("n_resamples", n_resamples, minimum=1)
    batch = check_int("batch", batch, minimum=1)
    d = x - y
    n = d.size
    observed = abs(d.mean())
    # Flips whose mean equals the observed one up to rounding count as "as far" (ties of the sum).
    bar = observed - 1e-12 * max(observed, np.abs(d).mean())
    if n < 63 and 2**n <= n_resamples:
        signs = ((np.arange(2**n)[:, None] >> np.arange(n)) & 1) * 2 - 1
        return float(np.mean(np.abs((signs * d).mean(axis=1)) >= bar))
    rng = np.random.default_rng(seed)
    hits = 0
    for start in range(0, n_resamples, batch):
        m = min(batch, n_resamples - start)
        signs = rng.integers(0, 2, size=(m, n)) * 2 - 1
        hits += int(np.sum(np.abs((signs * d).mean(axis=1)) >= bar))
    return float((1 + hits) / (n_resamples + 1))


def holm_adjust(p_values: np.ndarray) -> np.ndarray:
    """Holm's step-down adjustment of a family of p-values, in their given order.

    Sorted ascending, the ``i``-th smallest of ``m`` (from 1) becomes ``(m - i + 1) p_(i)``, capped at
    1 and made non-decreasing; an adjusted p-value below ``alpha`` rejects its hypothesis with the
    family-wise error rate kept at ``alpha`` under any dependence between the tests (Holm 1979,
    "A simple sequentially rejective multiple test procedure", Scandinavian Journal of Statistics 6).
    """
    p = np.asarray(p_values, dtype=np.float64)
    if p.ndim != 1:
        raise ValueError(f"p_values must be a 1-D array, got shape {p.shape}")
    if not ((p >= 0) & (p <= 1)).all():
        raise ValueError("p_values must lie in [0, 1]")
    m = p.size
    order = np.argsort(p, kind="stable")
    adjusted = np.maximum.accumulate(np.minimum(1.0, (m - np.arange(m)) * p[order]))
    out = np.empty(m)
    out[order] = adjusted
    return out


def _discordance(x: np.ndarray, y: np.ndarray, discordance: float | None) -> tuple[int, float]:
    a, b, c, d = _paired_counts(x, y)
    n = a + b + c + d
    psi = (b + c) / n if discordance is None else check_real("discordance", discordance, low=0.0, high=1.0)
    return n, psi


def paired_success_power(
    x: np.ndarray, y: np.ndarray, difference: float, alpha: float = 0.05, discordance: float | None = None
) -> float:
    """Power of McNemar's test, at two-sided level ``alpha``, to detect a true difference of paired
    success rates ``difference`` with as many pairs as ``x`` and ``y`` hold.

    The normal approximation of Connor (1987, "Sample size for testing differences in proportions
    for the paired-sample design", Biometrics 43: 207-211): with ``n`` pairs, discordance ``psi`` (the
    share of discordant pairs) and difference ``delta``, power is
    ``Phi((|delta| sqrt(n) - z_{1-alpha/2} sqrt(psi)) / sqrt(psi - delta^2))``. ``psi`` is the
    observed share of discordant pairs of ``x`` and ``y`` unless ``discordance`` is given. A
    difference larger than the discordance cannot happen (``|p10 - p01| <= p10 + p01``): refused.
    With ``psi`` 0 there is nothing to test: ``nan``.
    """
    from statistics import NormalDist

    n, psi = _discordance(x, y, discordance)
    delta = abs(check_real("difference", difference, low=-1.0, high=1.0))
    alpha = check_real("alpha", alpha, low=0.0, high=1.0, low_open=True, high_open=True)
    if delta > psi:
        raise ValueError(f"|difference| ({delta}) cannot exceed the discordance ({psi})")
    if psi == 0.0:
        return float("nan")
    spread = psi - delta * delta
    z = NormalDist().inv_cdf(1 - alpha / 2)
    if spread <= 0.0:  # every pair discordant, all one way: the test rejects whenever n is large enough
        return float(delta * math.sqrt(n) > z * math.sqrt(psi))
    return float(NormalDist().cdf((delta * math.sqrt(n) - z * math.sqrt(psi)) / math.sqrt(spread)))


def paired_detectable_difference(
    x: np.ndarray, y: np.ndarray, alpha: float = 0.05, power: float = 0.8, discordance: float | None = None
) -> float:
    """The smallest true difference of paired success rates that McNemar's test at two-sided level
    ``alpha`` detects with probability ``power``, with as many pairs as ``x`` and ``y`` and their
    observed discordance (or ``discordance``).

    It solves :func:`paired_success_power` for the difference:
    ``delta = sqrt(psi) (z_a sqrt(n) + z_b sqrt(n - z_a^2 + z_b^2)) / (n + z_b^2)``, with
    ``z_a = z_{1-alpha/2}`` and ``z_b = z_{power}``. ``nan`` where no difference the discordance
    allows (at most ``psi``) reaches that power, or where ``psi`` is 0.
    """
    from statistics import NormalDist

    n, psi = _discordance(x, y, discordance)
    alpha = check_real("alpha", alpha, low=0.0, high=1.0, low_open=True, high_open=True)
    power = check_real("power", power, low=0.0, high=1.0, low_open=True, high_open=True)
    za, zb = NormalDist().inv_cdf(1 - alpha / 2), NormalDist().inv_cdf(power)
    inside = n - za * za + zb * zb
    if psi == 0.0 or inside < 0:
        return float("nan")
    delta = math.sqrt(psi) * (za * math.sqrt(n) + zb * math.sqrt(inside)) / (n + zb * zb)
    return float(delta) if delta <= psi else float("nan")


def share_at_least(x: np.ndarray, threshold: float, confidence: float = 0.95) -> Estimate:
    """Share of the runs scoring at least ``threshold``, with its Wilson interval."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1 or x.size == 0:
        raise ValueError(f"x must be a non-empty 1-D array, got shape {x.shape}")
    threshold = check_real("threshold", threshold)
    return wilson_interval(int(np.sum(x >= threshold)), x.size, confidence)


@dataclass(frozen=True)
class PairedShare:
    """Two paired columns of scores where a score saturates: the share of each reaching a threshold
    and their paired difference, beside each column's IQM (which a saturated score pins at its top)."""

    threshold: float
    x: Estimate
    """Share of ``x`` at least ``threshold`` (Wilson)."""
    y: Estimate
    difference: Estimate
    """``x``'s share minus ``y``'s, Newcombe's paired interval."""
    p_value: float
    """McNemar's exact test on the pairs where one column reaches the threshold and the other not."""
    x_iqm: Estimate
    y_iqm: Estimate

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"threshold": self.threshold, "p_value": self.p_value}
        for name in ("x", "y", "difference", "x_iqm", "y_iqm"):
            out[name] = getattr(self, name).to_dict()
        return out


def paired_share_at_least(
    x: np.ndarray,
    y: np.ndarray,
    threshold: float,
    confidence: float = 0.95,
    n_resamples: int = 10000,
    seed: int = 0,
) -> PairedShare:
    """Where a score saturates (IQMs of 1.00 [1.00, 1.00] on both sides), compare the paired share of
    runs reaching ``threshold`` (``score >= threshold``) beside the IQMs: Wilson intervals of each
    share, Newcombe's interval of their paired difference and McNemar's exact p-value; the IQMs with
    their percentile-bootstrap intervals (seed ``seed``)."""
    x, y = _pairs(x, y)
    threshold = check_real("threshold", threshold)
    xs, ys = x >= threshold, y >= threshold
    return PairedShare(
        threshold=threshold,
        x=share_at_least(x, threshold, confidence),
        y=share_at_least(y, threshold, confidence),
        difference=newcombe_paired_difference(xs, ys, confidence),
        p_value=mcnemar_test(xs, ys),
        x_iqm=iqm_ci(x, confidence, n_resamples, seed),
        y_iqm=iqm_ci(y, confidence, n_resamples, seed),
    )


# -- across tasks (Agarwal et al. 2021) -----------------------------------------------------------
# ``scores`` of shape (runs, tasks), normalised so that tasks compare; a resample draws each task's
# runs from that task's own runs (the strata are the tasks: every task keeps its weight).


def _task_scores(scores: np.ndarray, name: str = "scores") -> np.ndarray:
    s = np.asarray(scores, dtype=np.float64)
    if s.ndim != 2 or s.size == 0:
        raise ValueError(f"{name} must be a non-empty (runs, tasks) array, got shape {s.shape}")
    if not np.isfinite(s).all():
        raise ValueError(f"{name} must be finite")
    return s


def aggregate_iqm(
    scores: np.ndarray, confidence: float = 0.95, n_resamples: int = 10000, seed: int = 0, batch: int = 1000
) -> Estimate:
    """IQM of the normalised scores of all runs of all tasks, with a task-stratified bootstrap
    interval: :func:`stratified_bootstrap_ci` of :func:`pooled_iqm` (rliable's aggregate IQM)."""
    s = _task_scores(scores)
    return stratified_bootstrap_ci(s, pooled_iqm, confidence, n_resamples, seed, batch)


def aggregate_probability_of_improvement(
    x: np.ndarray,
    y: np.ndarray,
    confidence: float = 0.95,
    n_resamples: int = 10000,
    seed: int = 0,
    batch: int = 1000,
) -> Estimate:
    """Across-task probability that condition ``x`` beats ``y``: the mean over tasks of each task's
    paired ``P(X > Y)`` (ties half; :func:`paired_probability_of_improvement`), with a
    task-stratified bootstrap interval.

    ``x`` and ``y`` have shape ``(runs, tasks)`` and are paired row by row within each task (the same
    seed under both conditions). A resample draws, for every task independently, ``runs`` pairs
    with replacement from that task's own pairs. Identical ``x`` and ``y`` give exactly 0.5.
    """
    xs, ys = _task_scores(x, "x"), _task_scores(y, "y")
    if xs.shape != ys.shape:
        raise ValueError(f"x and y must have one shape (paired runs per task), got {xs.shape} and {ys.shape}")
    n_resamples = check_int("n_resamples", n_resamples, minimum=1)
    batch = check_int("batch", batch, minimum=1)
    confidence = check_real("confidence", confidence, low=0.0, high=1.0, low_open=True, high_open=True)
    runs, tasks = xs.shape
    cols = np.arange(tasks)

    def poi(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # (..., runs, tasks) -> (...,)
        return ((a > b).mean(axis=-2) + 0.5 * (a == b).mean(axis=-2)).mean(axis=-1)

    stats = np.empty(n_resamples)
    for start, idx in _stratified_indices(runs, tasks, n_resamples, batch, seed):
        stats[start : start + idx.shape[0]] = poi(xs[idx, cols], ys[idx, cols])
    tail = (1 - confidence) / 2
    low, high = np.quantile(stats, [tail, 1 - tail])
    return Estimate(float(poi(xs, ys)), float(low), float(high), "stratified-bootstrap-percentile-paired-poi")


@dataclass(frozen=True)
class Profile:
    """A performance profile: per threshold ``tau``, the fraction of runs scoring above it, with a
    pointwise band."""

    taus: np.ndarray
    value: np.ndarray
    low: np.ndarray
    high: np.ndarray
    method: str

    def to_dict(self) -> dict[str, Any]:
        return {
            "taus": self.taus.tolist(),
            "value": self.value.tolist(),
            "low": self.low.tolist(),
            "high": self.high.tolist(),
            "method": self.method,
        }


def performance_profile(
    scores: np.ndarray,
    taus: np.ndarray,
    confidence: float = 0.95,
    n_resamples: int = 10000,
    seed: int = 0,
    batch: int = 1000,
) -> Profile:
    """Performance profile of normalised ``scores`` (shape ``(runs, tasks)``): for each ``tau`` the
    fraction of all runs with a score strictly above ``tau`` (rliable's score distribution), with
    pointwise task-stratified bootstrap percentile bands (every ``tau`` read off the same
    resamples, those of :func:`stratified_bootstrap_ci` with the same ``seed``)."""
    s = _task_scores(scores)
    t = np.asarray(taus, dtype=np.float64)
    if t.ndim != 1 or t.size == 0 or not np.isfinite(t).all():
        raise ValueError(f"taus must be a non-empty 1-D array of finite thresholds, got shape {t.shape}")
    n_resamples = check_int("n_resamples", n_resamples, minimum=1)
    batch = check_int("batch", batch, minimum=1)
    confidence = check_real("confidence", confidence, low=0.0, high=1.0, low_open=True, high_open=True)
    runs, tasks = s.shape
    cols = np.arange(tasks)
    # A resample's fractions from its sorted scores: (count above tau) = N - searchsorted(right).
    stats = np.empty((n_resamples, t.size))
    for start, idx in _stratified_indices(runs, tasks, n_resamples, batch, seed):
        pooled = np.sort(s[idx, cols].reshape(idx.shape[0], -1), axis=1)
        for j, row in enumerate(pooled):
            stats[start + j] = 1.0 - np.searchsorted(row, t, side="right") / row.size
    tail = (1 - confidence) / 2
    low, high = np.quantile(stats, [tail, 1 - tail], axis=0)
    value = (s.reshape(-1)[:, None] > t[None, :]).mean(axis=0)
    return Profile(t, value.astype(np.float64), low, high, "stratified-bootstrap-percentile-profile")
