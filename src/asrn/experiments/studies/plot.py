"""Each study's figure, drawn from its saved ``curves.csv`` and ``summary.json`` only.

So a figure can be redrawn without rerunning: :func:`plot_study` reads the files and writes
``<study>/<study>.png`` and ``.pdf`` through the output folder.
"""

from __future__ import annotations

import csv
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from asrn._io import OutputDir, read_json

COLOURS = {"none": "tab:red", "frozen": "tab:green", "window": "tab:blue", "periodic": "tab:purple"}


def read_curves(folder: Path) -> dict[tuple[str, str], dict[str, np.ndarray]]:
    """``(setting, strategy) -> {"pull", "fraction_best", "mean_regret", "refit"}`` from ``curves.csv``."""
    grouped: dict[tuple[str, str], dict[str, list]] = defaultdict(lambda: defaultdict(list))
    with open(folder / "curves.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            setting = next(iter(row.values()))
            key = (setting, row["strategy"])
            for name in ("pull", "fraction_best", "mean_regret"):
                grouped[key][name].append(float(row[name]))
            grouped[key]["refit"] = row["refit"]
    return {k: {n: (np.array(v) if n != "refit" else v) for n, v in d.items()} for k, d in grouped.items()}


def _curve_panel(ax: Any, curves: dict, setting: str, title: str, log_x: bool = False) -> None:
    for (s, label), c in curves.items():
        if s == setting:
            # Long games: K = T / 10 dashed beside the fixed K (the setting is then T).
            ls = "--" if s.isdigit() and label == f"frozen K={int(s) // 10}" else "-"
            ax.plot(c["pull"], c["fraction_best"], color=COLOURS.get(c["refit"]), label=label, lw=1.2, ls=ls)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("pull")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    if log_x:
        ax.set_xscale("symlog", linthresh=1000)
    ax.legend(fontsize=7, loc="lower left")


def _final(summary: dict, key: str) -> str:
    return ", ".join(
        f"{r['strategy']}: {r['fraction_best']['value']:.2f}" for r in summary["rows"] if str(r[key]) == key
    )


def _many_boring(axes, curves: dict, summary: dict) -> None:
    for ax, m in zip(axes, ("1", "3", "9"), strict=True):
        _curve_panel(ax, curves, m, f"{m} boring arm{'s' if m != '1' else ''} + 1 interesting")
    axes[0].set_ylabel("fraction on the best arm")


def _long_games(axes, curves: dict, summary: dict) -> None:
    by_label: dict[str, list] = defaultdict(list)
    for r in summary["rows"]:
        label = r["strategy"].replace(f"K={r['pulls'] // 10}", "K=T/10") if r["refit"] == "frozen" else r["strategy"]
        by_label[label].append((r["pulls"], r["fraction_best"]))
    ax = axes[0]
    for label, points in by_label.items():
        t = [p for p, _ in points]
        est = [f for _, f in points]
        refit = "none" if label == "no ASRN" else label.split()[0]
        # Wilson bounds are rounded: at 0 or 1 a bound can sit a hair inside the estimate.
        err = [[max(0.0, f["value"] - f["low"]) for f in est], [max(0.0, f["high"] - f["value"]) for f in est]]
        style = "--" if "T/10" in label else "-"
        ax.errorbar(
            t,
            [f["value"] for f in est],
            yerr=err,
            label=label,
            color=COLOURS.get(refit),
            ls=style,
            marker="o",
            capsize=3,
        )
    ax.set_xscale("log")
    ax.set_xlabel("pulls T")
    ax.set_ylabel("final fraction on the best arm")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("after T pulls (95% Wilson intervals)", fontsize=10)
    longest = str(max(r["pulls"] for r in summary["rows"]))
    _curve_panel(axes[1], curves, longest, f"T = {int(longest):.0e}: per pull")


def _changing(axes, curves: dict, summary: dict) -> None:
    titles = {"swap": "the arms swap variances at T/2", "drift": "drifting means (step 0.01)"}
    for ax, scenario in zip(axes, ("swap", "drift"), strict=True):
        _curve_panel(ax, curves, scenario, titles[scenario])
        if scenario == "swap":
            pulls = max(r["pulls"] for r in summary["rows"])
            ax.axvline(pulls // 2, color="grey", ls=":", lw=1)
    axes[0].set_ylabel("fraction on the currently best arm")


_PANELS = {"many-boring": (3, _many_boring), "long-games": (2, _long_games), "changing": (2, _changing)}
_TITLES = {
    "many-boring": "Several boring areas: fraction of agents whose greedy arm is the interesting one",
    "long-games": "Long games: does a frozen fit fail as T grows? (fig 2's bandit)",
    "changing": "A changing game: frozen, window and periodic refits",
}


def plot_study(study: str, owner: OutputDir) -> list[Path]:
    """Draw ``study``'s figure from its files in ``owner``; return the PNG and PDF paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = owner.path / study
    summary = read_json(folder / "summary.json", what=f"{study} summary")
    curves = read_curves(folder)
    n, draw = _PANELS[study]
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.6), squeeze=False)
    draw(list(axes[0]), curves, summary)
    fig.suptitle(f"{_TITLES[study]}; {summary['agents']} agents", fontsize=10)
    fig.tight_layout()
    png = owner.save_figure(fig, f"{study}/{study}.png", close=False)
    pdf = owner.save_figure(fig, f"{study}/{study}.pdf")
    return [png, pdf]
