"""The drive's measures of one run, from its episodes and evaluations alone (paper fig 7).

- :func:`metric_curve`: the paper's, on training episodes: for each episode index the longest
  drive (seconds) among the last 20 episodes, box-filtered over 30 episodes ('valid' mode); its
  final value per run is ``final_metric``;
- :func:`eval_mean_seconds`: the primary score, the mean greedy drive over the episodes of the
  run's last three evaluations;
- :func:`mean_curve`: the mean drive length, box-filtered (a companion of the paper's metric).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from asrn.experiments.drive.config import BOX, LAST_EPISODES, LAST_EVALUATIONS


def metric_curve(seconds: Any) -> np.ndarray:
    """The paper's fig 7 metric of one run: max over the last 20 episodes, then a 30-episode box filter.

    Point ``i`` of the max is over episodes ``i-19 .. i`` (defined from episode 19 on); the box
    filter is in 'valid' mode, so a run of ``E`` episodes gives ``E - 19 - 29`` points.
    """
    x = np.asarray(seconds, dtype=np.float64)
    if x.size < LAST_EPISODES + BOX - 1:
        return np.empty(0)
    windows = np.lib.stride_tricks.sliding_window_view(x, LAST_EPISODES)
    longest = windows.max(axis=1)
    return np.convolve(longest, np.ones(BOX) / BOX, mode="valid")


def final_metric(seconds: list[float]) -> float:
    """The last point of :func:`metric_curve` (NaN for a run too short to have one)."""
    curve = metric_curve(seconds)
    return float(curve[-1]) if curve.size else float("nan")


def mean_curve(seconds: Any) -> np.ndarray:
    """Episode length (seconds) box-filtered over 30 episodes: a companion of :func:`metric_curve`
    that, unlike the longest drive, does not sit at the time limit once a single episode reaches it."""
    x = np.asarray(seconds, dtype=np.float64)
    if x.size < BOX:
        return np.empty(0)
    return np.convolve(x, np.ones(BOX) / BOX, mode="valid")


def eval_mean_seconds(evaluations: list[dict[str, Any]]) -> float:
    """Mean greedy drive length over the episodes of the last :data:`LAST_EVALUATIONS` evaluations."""
    steps = sorted({int(e["step"]) for e in evaluations})[-LAST_EVALUATIONS:]
    chosen = [float(e["seconds"]) for e in evaluations if int(e["step"]) in steps]
    return float(np.mean(chosen)) if chosen else float("nan")


__all__ = ["eval_mean_seconds", "final_metric", "mean_curve", "metric_curve"]
