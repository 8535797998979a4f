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
    rng = np.random.default_rng(seed)
    cols = np.arange(tasks)
    stats = np.empty(n_resamples)
    # Batched so that memory stays at batch * runs * tasks values whatever n_resamples is.
    for start in range(0, n_resamples, batch):
        m = min(batch, n_resamples - start)
        idx = rng.integers(0, runs, size=(m, runs, tasks))
        stats[start : start + m] = statistic(s[idx, cols])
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
