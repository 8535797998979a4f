"""The dose-response figure: success, the share of seeds scoring >= 0.99 (where the IQM saturates)
and the score IQM against the amount of noise, one column per algorithm, drawn from
``summary.json`` alone."""

from __future__ import annotations

from typing import Any

import numpy as np

from asrn.experiments.dose_response.config import DEFAULT_CONDITIONS, SHARE_THRESHOLD
from asrn.experiments.dose_response.report import loss_label

COLOURS = {"asrn": "tab:red", "uniform": "tab:blue", "inverted": "tab:green", "oracle-boring": "tab:purple"}
NAMES = {
    "asrn": "asrn: c N_b",
    "uniform": "uniform: c sigma_matched",
    "inverted": "inverted: c N_(B-1-b), matched",
    "oracle-boring": "oracle-boring: boring choice only, matched",
}


def plot_dose(summary: dict[str, Any]) -> Any:
    from asrn.experiments.consultant.plot import _pyplot

    plt = _pyplot()
    algos = list(summary["algos"])
    metrics = (
        ("success_fraction", "success fraction [95% Wilson]"),
        ("share", f"share of seeds scoring >= {SHARE_THRESHOLD:g} [95% Wilson]"),
        ("score_iqm", "score IQM [95% bootstrap]"),
    )
    fig, axes = plt.subplots(len(metrics), len(algos), figsize=(5.2 * len(algos), 9.0), squeeze=False, sharex=True)
    conditions = list(summary.get("conditions") or DEFAULT_CONDITIONS)
    offsets = {c: 0.12 * (i - (len(conditions) - 1) / 2) for i, c in enumerate(conditions)}
    for j, algo in enumerate(algos):
        s = summary["algos"][algo]
        for i, (metric, label) in enumerate(metrics):
            ax = axes[i][j]
            for cond in conditions:
                cells = s["conditions"][cond]
                keys = list(cells)
                x = np.arange(len(keys)) + offsets[cond]
                if any(metric not in cells[k] for k in keys):  # a summary written before the metric
                    continue
                v = np.array([cells[k][metric]["value"] for k in keys])
                lo = v - np.array([cells[k][metric]["low"] for k in keys])
                hi = np.array([cells[k][metric]["high"] for k in keys]) - v
                ax.errorbar(
                    x, v, yerr=[lo, hi], fmt="o-", color=COLOURS[cond], capsize=3, label=NAMES[cond], markersize=4
                )
                ax.set_xticks(np.arange(len(keys)), keys)
            ax.axhline(0.5, color="0.7", linestyle=":", linewidth=1)
            ax.set_ylim(-0.03, 1.03)
            ax.set_ylabel(label, fontsize=9)
            if i == 0:
                n = next(iter(s["conditions"]["asrn"].values()))["n_seeds"]
                ax.set_title(
                    f"{algo.upper()}: boring reward {s.get('mu_boring', 0.0):g}, interesting sigma "
                    f"{s.get('sigma_interesting', 10.0):g}{loss_label(s)}\n"
                    f"{n} seeds per point, sigma_matched {s['sigma_matched']:.2f}",
                    fontsize=9,
                )
            if i == len(metrics) - 1:
                ax.set_xlabel("amount of noise c")
        axes[0][j].legend(fontsize=8, loc="best")
    fig.suptitle("Manipulative consultant: adaptivity or amount? (JAX engine)", fontsize=10)
    fig.tight_layout()
    return fig


__all__ = ["plot_dose"]
