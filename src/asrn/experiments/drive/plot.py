"""The drive's figures: ``drive.png`` (the paper's metric, the mean drive length and the greedy
evaluations over training) and ``drive-seeds.png`` (every seed's scores with each variant's IQM
and interval, and asrn's probability of improvement over each other variant)."""

from __future__ import annotations

from typing import Any

import numpy as np

from asrn.experiments.drive.config import BOX, DRIVE_VARIANTS, ENV_ID, LAST_EPISODES
from asrn.experiments.drive.measures import mean_curve, metric_curve

_COLOURS = {
    "none": "tab:blue",
    "uniform": "tab:green",
    "uniform-matched": "tab:olive",
    "normalized": "tab:purple",
    "asrn": "tab:red",
}


def _stack(series: list[np.ndarray]) -> np.ndarray:
    n = min(len(c) for c in series)
    return np.stack([c[:n] for c in series])


def plot_curves(runs: dict[tuple[str, int], dict[str, Any]]):
    """``drive.png``: per variant over its finished runs, the three curves over training."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(16, 4))
    for variant in DRIVE_VARIANTS:
        done = [r for (v, _), r in sorted(runs.items()) if v == variant and r["done"] is not None]
        seconds = [np.array([e["seconds"] for e in r["episodes"]]) for r in done]
        metric = [c for c in map(metric_curve, seconds) if c.size]
        lengths = [c for c in map(mean_curve, seconds) if c.size]
        label = f"{variant} ({len(done)} seed{'s' if len(done) != 1 else ''})"
        colour = _COLOURS[variant]
        for ax, curves, offset in ((axes[0], metric, LAST_EPISODES + BOX - 1), (axes[1], lengths, BOX)):
            if curves:
                stack = _stack(curves)
                x = np.arange(stack.shape[1]) + offset
                ax.plot(x, stack.mean(axis=0), color=colour, label=label)
                ax.fill_between(x, stack.min(axis=0), stack.max(axis=0), color=colour, alpha=0.15)
        _plot_evaluations(axes[2], done, colour, label)
    titles = (
        f"paper's metric: longest of last {LAST_EPISODES} drives, box {BOX}",
        f"mean drive length, box {BOX}",
        "greedy evaluation: mean drive per evaluation",
    )
    for ax, title, xlabel in zip(axes, titles, ("episode", "episode", "training step"), strict=True):
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("seconds")
        if ax.lines:
            ax.legend(fontsize=8)
    fig.suptitle(f"DQN on {ENV_ID}: mean over seeds, band min..max", fontsize=11)
    fig.tight_layout()
    return fig


def _plot_evaluations(ax, done: list[dict[str, Any]], colour: str, label: str) -> None:
    per_step: dict[int, list[float]] = {}
    for run in done:
        for e in run["evaluations"]:
            per_step.setdefault(int(e["step"]), []).append(float(e["seconds"]))
    if per_step:
        steps = sorted(per_step)
        ax.plot(steps, [np.mean(per_step[s]) for s in steps], "o-", color=colour, label=label)


def plot_seeds(summary: dict[str, Any]):
    """``drive-seeds.png``: every finished seed's scores, the IQM intervals, the probabilities of improvement."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(17, 4), gridspec_kw={"width_ratios": [2, 2, 1.3]})
    _plot_improvement(axes[2], summary["variants"].get("asrn", {}).get("probability_of_improvement", {}))
    # Variants with no finished seed yet get no column.
    variants = [v for v, e in summary["variants"].items() if e["n_seeds"]]
    for ax, key in zip(axes[:2], ("eval_mean_seconds", "final_metric"), strict=True):
        for i, variant in enumerate(variants):
            entry = summary["variants"][variant]
            values = [s[key] for s in entry["seeds"].values() if s["finished"] and s[key] is not None]
            jitter = np.linspace(-0.15, 0.15, len(values)) if len(values) > 1 else np.zeros(len(values))
            ax.scatter(i + jitter, values, s=14, color=_COLOURS[variant], alpha=0.7)
            if key in entry:
                est = entry[key]
                ax.errorbar(
                    i + 0.3,
                    est["value"],
                    yerr=[[est["value"] - est["low"]], [est["high"] - est["value"]]],
                    fmt="D",
                    color="black",
                    capsize=4,
                )
        ticks = [f"{v}\n({summary['variants'][v]['n_seeds']} seeds)" for v in variants]
        ax.set_xticks(range(len(variants)), ticks)
        ax.set_xlim(-0.5, len(variants) - 0.4)
        ax.set_ylabel("seconds")
        ax.set_title(f"{key} per seed; black: IQM with 95% stratified-bootstrap interval", fontsize=9)
    fig.tight_layout()
    return fig


def _plot_improvement(ax, poi: dict[str, dict[str, float]]) -> None:
    """``P(asrn > other)`` on ``eval_mean_seconds`` with its interval, one row per other variant."""
    ax.axvline(0.5, color="grey", linestyle="--", linewidth=1)
    ax.set_xlim(0.0, 1.0)
    ax.set_title("P(asrn > variant), eval_mean_seconds, 95% interval", fontsize=9)
    if not poi:
        ax.text(0.5, 0.5, "no other variant finished yet", ha="center", va="center", transform=ax.transAxes)
        ax.set_yticks([])
        return
    names = list(poi)
    for i, name in enumerate(names):
        e = poi[name]
        ax.errorbar(
            e["value"], i, xerr=[[e["value"] - e["low"]], [e["high"] - e["value"]]], fmt="o", color="black", capsize=4
        )
    ax.set_yticks(range(len(names)), names)
    ax.set_ylim(-0.6, len(names) - 0.4)
    ax.set_xlabel("probability of improvement")


__all__ = ["plot_curves", "plot_seeds"]
