"""The consultant's figures, drawn from the saved summary and curves only.

- :func:`plot_curves`: the paper's fig 3 for a deep learner: per variant, the mean TD loss of the
  learned boring and interesting transitions over training (mean over seeds, band: quartiles);
- :func:`plot_seeds`: every seed's score with the interquartile mean and its interval, the success
  fraction with its Wilson interval, and asrn's probability of improvement over each variant.
"""

from __future__ import annotations

from typing import Any

import numpy as np

COLOURS = {"boring": "tab:blue", "interesting": "tab:red"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_curves(summary: dict[str, Any], curves: dict[str, np.ndarray]) -> Any:
    plt = _pyplot()
    variants = list(summary["variants"])
    cols = min(3, len(variants))
    rows = -(-len(variants) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), sharey=True, squeeze=False)
    x = curves["steps"]
    for ax, variant in zip(axes.flat, variants, strict=False):
        for choice, colour in COLOURS.items():
            stack = curves[f"{variant}/{choice}"]
            ok = np.isfinite(stack).any(axis=0)
            if stack.size == 0 or not ok.any():
                continue
            with np.errstate(all="ignore"):
                mean = np.nanmean(stack[:, ok], axis=0)
                lo, hi = np.nanpercentile(stack[:, ok], [25, 75], axis=0)
            ax.plot(x[ok], mean, color=colour, label=f"{choice} transitions")
            ax.fill_between(x[ok], lo, hi, color=colour, alpha=0.2, linewidth=0)
        e = summary["variants"][variant]
        s = e["success_fraction"]
        title = f"{variant}: {e['successes']}/{e['n_seeds']} interesting [{s['low']:.2f}, {s['high']:.2f}]"
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("environment step")
        ax.set_yscale("log")
    for ax in axes.flat[len(variants) :]:
        ax.set_visible(False)
    for ax in axes[:, 0]:
        ax.set_ylabel("mean |TD error| learned")
    axes[0][0].legend(fontsize=8)
    units = " (normalized: in normalised reward units)" if "normalized" in variants else ""
    fig.suptitle(f"Manipulative consultant, {summary['algo'].upper()}: TD losses by choice{units}", fontsize=10)
    fig.tight_layout()
    return fig


def plot_seeds(summary: dict[str, Any]) -> Any:
    plt = _pyplot()
    variants = list(summary["variants"])
    entries = summary["variants"]
    fig, (ax_s, ax_f, ax_p) = plt.subplots(1, 3, figsize=(13, 3.8), gridspec_kw={"width_ratios": [3, 2, 2]})
    jitter = np.random.default_rng(0)  # only spreads the dots sideways
    for i, v in enumerate(variants):
        scores = np.array(entries[v]["scores"])
        ax_s.scatter(i + jitter.uniform(-0.18, 0.18, scores.size), scores, s=10, alpha=0.6, color="tab:gray")
        q = entries[v]["score_iqm"]
        ax_s.errorbar(i, q["value"], yerr=[[q["value"] - q["low"]], [q["high"] - q["value"]]], fmt="o",
                      color="black", capsize=4)  # fmt: skip
        f = entries[v]["success_fraction"]
        ax_f.errorbar(i, f["value"], yerr=[[f["value"] - f["low"]], [f["high"] - f["value"]]], fmt="s",
                      color="tab:green", capsize=4)  # fmt: skip
    for ax, label in ((ax_s, "per-seed score, IQM [95% CI]"), (ax_f, "success fraction [95% Wilson]")):
        ax.set_xticks(range(len(variants)), variants, rotation=30, ha="right", fontsize=8)
        ax.axhline(0.5, color="0.7", linestyle=":", linewidth=1)
        ax.set_ylim(-0.03, 1.03)
        ax.set_title(label, fontsize=9)
    poi = entries.get("asrn", {}).get("probability_of_improvement", {})
    for i, p in enumerate(poi.values()):
        ax_p.errorbar(p["value"], i, xerr=[[p["value"] - p["low"]], [p["high"] - p["value"]]], fmt="o",
                      color="tab:purple", capsize=4)  # fmt: skip
    ax_p.set_yticks(range(len(poi)), [f"asrn > {o}" for o in poi], fontsize=8)
    ax_p.axvline(0.5, color="0.7", linestyle=":", linewidth=1)
    ax_p.set_xlim(0, 1)
    ax_p.set_title("probability of improvement [95% CI]", fontsize=9)
    fig.suptitle(f"Manipulative consultant, {summary['algo'].upper()}: per-seed results", fontsize=10)
    fig.tight_layout()
    return fig


__all__ = ["plot_curves", "plot_seeds"]
