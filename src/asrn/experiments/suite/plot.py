"""The suite's figures: per algorithm a forest plot of the paired differences, the aggregate IQM
per condition, the performance profiles with their bands, and the learning curves per task."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

COLOURS = {"none": "#555555", "asrn": "#d62728", "uniform-matched": "#1f77b4"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def forest(summary: dict[str, Any], algo: str) -> Any:
    """Per task, ``asrn - none`` and ``asrn - uniform-matched`` (mean paired difference of final
    returns, scaled by the task's ``R_ref - R_random`` where it has one) with 95% intervals; a filled
    marker where the difference survives Holm's adjustment over the report, a hollow one where not."""
    plt = _plt()
    tasks = [t for t in summary["tasks"] if t["algo"] == algo]
    fig, ax = plt.subplots(figsize=(7, 0.35 * max(len(tasks), 3) + 1.2))
    scale = {}
    for t in tasks:
        rr = summary["r_random"].get(t["task"].split("+", 1)[0])
        ref = _ref(t["task"])
        scale[t["task"]] = (ref - rr) if (ref is not None and rr is not None and ref != rr) else 1.0
    for comp, colour, dy in (
        ("asrn - none", COLOURS["none"], -0.15),
        ("asrn - uniform-matched", COLOURS["uniform-matched"], 0.15),
    ):
        for i, t in enumerate(tasks):
            e = t["comparisons"].get(comp)
            if not e or e["difference"]["value"] is None:
                continue
            s = scale[t["task"]]
            d = e["difference"]
            resolved = e.get("verdict_holm") in ("helps", "hurts")
            ax.errorbar(
                d["value"] / s,
                i + dy,
                xerr=[[(d["value"] - d["low"]) / s], [(d["high"] - d["value"]) / s]],
                fmt="o",
                color=colour,
                markerfacecolor=colour if resolved else "white",
                ms=4,
                label=comp if i == 0 else None,
            )
    ax.axvline(0, color="black", lw=0.8)
    ax.set_yticks(range(len(tasks)), [t["task"] for t in tasks], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel(
        "paired difference of final return / (R_ref - R_random)  [95% bootstrap]\n"
        "filled: resolved after Holm's adjustment over the report; hollow: not",
        fontsize=8,
    )
    ax.set_title(f"{algo.upper()}: ASRN against no noise and against uniform noise of the same RMS", fontsize=10)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    return fig


def _ref(task: str) -> float | None:
    from asrn.experiments.suite.tasks import TASKS

    t = TASKS.get(task)
    return None if t is None else t.r_ref


def aggregate_iqm(summary: dict[str, Any]) -> Any:
    plt = _plt()
    algos = list(summary["aggregate"])
    fig, ax = plt.subplots(figsize=(6, 0.9 * max(len(algos), 1) + 1.5))
    for i, algo in enumerate(algos):
        for j, variant in enumerate(("none", "asrn", "uniform-matched")):
            e = summary["aggregate"][algo]["iqm"].get(variant)
            if not e or e["value"] is None:
                continue
            y = i + (j - 1) * 0.22
            ax.errorbar(
                e["value"],
                y,
                xerr=[[e["value"] - e["low"]], [e["high"] - e["value"]]],
                fmt="s",
                color=COLOURS[variant],
                label=variant if i == 0 else None,
            )
    ax.set_yticks(range(len(algos)), [a.upper() for a in algos])
    ax.invert_yaxis()
    ax.set_xlabel("IQM of normalised scores over every run of every task [95% task-stratified bootstrap]")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def profiles(summary: dict[str, Any]) -> Any:
    plt = _plt()
    algos = list(summary["aggregate"])
    fig, axes = plt.subplots(1, max(len(algos), 1), figsize=(5 * max(len(algos), 1), 3.6), squeeze=False)
    for ax, algo in zip(axes[0], algos, strict=False):
        for variant, p in summary["aggregate"][algo]["profiles"].items():
            taus = np.asarray(p["taus"])
            ax.plot(taus, p["value"], color=COLOURS[variant], label=variant)
            ax.fill_between(taus, p["low"], p["high"], color=COLOURS[variant], alpha=0.2, lw=0)
        ax.set_title(algo.upper())
        ax.set_xlabel("normalised score tau")
        ax.set_ylabel("fraction of runs with score > tau")
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def curves(result_curves: dict[tuple[str, str, str], np.ndarray], algo: str) -> Any:
    """Training-episode return per stretch of the run: mean over seeds with a 95% band."""
    plt = _plt()
    tasks = sorted({t for (t, a, _) in result_curves if a == algo})
    n = max(len(tasks), 1)
    cols = min(4, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.4 * rows), squeeze=False)
    for ax, task in zip(axes.flat, tasks, strict=False):
        for variant in ("none", "asrn", "uniform-matched"):
            c = result_curves.get((task, algo, variant))
            if c is None or c.size == 0:
                continue
            with np.errstate(invalid="ignore"):
                m = np.nanmean(c, axis=0)
                half = 1.96 * np.nanstd(c, axis=0) / np.sqrt(np.maximum(np.sum(np.isfinite(c), axis=0), 1))
            x = (np.arange(c.shape[1]) + 0.5) / c.shape[1]
            ax.plot(x, m, color=COLOURS[variant], lw=1, label=variant)
            ax.fill_between(x, m - half, m + half, color=COLOURS[variant], alpha=0.2, lw=0)
        ax.set_title(task, fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(tasks) :]:
        ax.axis("off")
    if tasks:
        axes.flat[0].legend(fontsize=6)
    fig.supxlabel("fraction of training", fontsize=8)
    fig.supylabel("training-episode return", fontsize=8)
    fig.tight_layout()
    return fig


__all__ = ["aggregate_iqm", "curves", "forest", "profiles"]
