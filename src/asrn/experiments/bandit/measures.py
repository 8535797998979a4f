"""The quantities read from the bandit runs, with their 95% intervals.

Pure functions of arrays: where an agent's preference flips (fig 4), where a row of fig 5 falls
below one half, fig 3's loss windows, and the estimates a summary holds (Wilson for fractions,
bootstrap over agents for pooled ratios).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from asrn.stats import Estimate, bootstrap_ci, wilson_interval


def trap_events(q: np.ndarray) -> tuple[list[int], list[int]]:
    """Pulls after which the greedy preference flips: into the trap (right -> left) and out of it.

    ``q`` has shape ``(1 + pulls, 2)``: the initial Q, then Q after each pull; pull indices count
    from 0.
    """
    right = q[:, 1] > q[:, 0]
    flips = np.flatnonzero(right[1:] != right[:-1]) + 1
    entries = [int(t) - 1 for t in flips if not right[t]]
    exits = [int(t) - 1 for t in flips if right[t]]
    return entries, exits


def fig5_border(sigma_right: np.ndarray, fraction: np.ndarray) -> float:
    """The sigma_right where a row's fraction preferring right first falls below one half
    (linear interpolation between cells); NaN if it never does."""
    below = np.flatnonzero(fraction < 0.5)
    if below.size == 0:
        return float("nan")
    j = int(below[0])
    if j == 0:
        return float(sigma_right[0])
    f0, f1 = fraction[j - 1], fraction[j]
    return float(sigma_right[j - 1] + (f0 - 0.5) / (f0 - f1) * (sigma_right[j] - sigma_right[j - 1]))


def fig3_windows(pulls: int) -> dict[str, tuple[int, int]]:
    """Pull windows over which fig 3's loss levels are measured.

    ``mid`` (30-60% of the pulls) is where the published no-ASRN right-preferring curve still has
    agents; ``late`` (the last 20%) is where every curve has settled.
    """
    return {"mid": (int(0.3 * pulls), int(0.6 * pulls)), "late": (int(0.8 * pulls), pulls)}


def estimate_dict(e: Estimate) -> dict[str, float | str | None]:
    """An estimate as JSON-ready data: non-finite numbers become ``None`` (``null``)."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in e.to_dict().items()}


def fraction(successes: int, n: int) -> dict[str, Any]:
    """``successes / n`` with its Wilson 95% interval, and the two counts."""
    return {**estimate_dict(wilson_interval(int(successes), int(n))), "successes": int(successes), "n": int(n)}


def pooled_ratio(num: np.ndarray, den: np.ndarray, seed: int) -> dict[str, Any]:
    """``sum(num) / sum(den)`` over agents, with a bootstrap interval resampling agents.

    NaN (written ``null``) when no agent contributes.
    """
    keep = den > 0
    if not keep.any():
        return {"value": None, "low": None, "high": None, "method": "bootstrap-percentile", "agents": 0}
    num, den = num[keep], den[keep]

    def ratio(idx: np.ndarray, axis: int | None = None) -> np.ndarray:
        idx = idx.astype(np.intp)
        if axis is None:
            return num[idx].sum() / den[idx].sum()
        return num[idx].sum(axis=axis) / den[idx].sum(axis=axis)

    est = bootstrap_ci(np.arange(num.size, dtype=np.float64), ratio, n_resamples=2000, seed=seed)
    return {**estimate_dict(est), "agents": int(num.size)}
