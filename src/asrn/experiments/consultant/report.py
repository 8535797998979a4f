"""``summary.json`` and the figures of a consultant folder, from its saved files alone.

Per variant: the number of seeds, the successes (final greedy policy picks the interesting choice
on more than half of the fresh observations) with a 95% Wilson interval, the per-seed score's
interquartile mean with a stratified-bootstrap interval, the final mean TD loss of boring and of
interesting transitions (mean over seeds); under ``asrn`` the probability of improvement over each
other variant on the per-seed score (rliable's definitions, :mod:`asrn.stats`); and what
difference this many seeds could detect.
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from asrn._io import OutputDir, read_json
from asrn.stats import (
    detectable_difference,
    format_estimate,
    probability_of_improvement,
    stratified_bootstrap_ci,
    wilson_interval,
)

SCORE = "per seed: fraction of fresh observations on which the final greedy policy picks the interesting choice"
SUCCESS = "final greedy policy picks the interesting choice on more than half of the fresh observations"


def variant_entry(rows: list[dict[str, str]]) -> dict[str, Any]:
    """The summary of one variant's seeds (rows of ``seeds.csv``)."""
    scores = np.array([float(r["score"]) for r in rows])
    wins = int(sum(r["success"] == "True" for r in rows))
    return {
        "n_seeds": len(rows),
        "successes": wins,
        "success_fraction": wilson_interval(wins, len(rows)).to_dict(),
        "score_iqm": stratified_bootstrap_ci(scores.reshape(-1, 1)).to_dict(),
        "score_mean": float(scores.mean()),
        "td_boring_final_mean": _mean(rows, "td_boring_final"),
        "td_interesting_final_mean": _mean(rows, "td_interesting_final"),
        "interesting_share_final_mean": _mean(rows, "interesting_share_final"),
        "reward_scale_mean": _mean(rows, "reward_scale"),
        "scores": scores.tolist(),
    }


def _mean(rows: list[dict[str, str]], key: str) -> float:
    x = np.array([float(r[key]) if r.get(key) not in (None, "") else math.nan for r in rows])
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else math.nan


def improvement(entries: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """``P(asrn > other)`` on the per-seed score for every other variant, with its interval."""
    mine = np.array(entries["asrn"]["scores"])
    return {
        v: probability_of_improvement(mine, np.array(e["scores"])).to_dict() for v, e in entries.items() if v != "asrn"
    }


MIN_POWER_SEEDS = 3
"""Below this many seeds per variant no power sentence is written."""


def detectable(entries: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The smallest differences this design detects (two-sided 5% test, 80% power, normal approximation)."""
    n = min(e["n_seeds"] for e in entries.values())
    if n < MIN_POWER_SEEDS:  # a between-seed spread from one or two seeds says nothing
        return {
            "n_seeds": n,
            "sentence": (
                f"With {n} seed{'s' if n != 1 else ''} per variant no difference can be resolved; "
                f"the design's power is stated from {MIN_POWER_SEEDS} seeds on."
            ),
        }
    scores = [np.array(e["scores"]) for e in entries.values()]
    sd = float(np.sqrt(np.mean([s.var(ddof=1) if s.size > 1 else 0.0 for s in scores])))
    score_diff = detectable_difference(sd, n)
    fraction_diff = detectable_difference(0.5, n)
    return {
        "n_seeds": n,
        "score_sd_pooled": sd,
        "score_difference": score_diff,
        "success_fraction_difference": fraction_diff,
        "sentence": (
            f"With {n} seeds per variant, a two-sided test at the 5% level detects with 80% power a difference "
            f"of about {score_diff:.2f} in mean per-seed score (pooled sd {sd:.2f}) and of about "
            f"{fraction_diff:.2f} in success fraction (at the worst case p = 0.5); smaller true differences "
            "may go unresolved."
        ),
    }


def summarise(run: dict[str, Any], rows: list[dict[str, str]]) -> dict[str, Any]:
    entries = {v: variant_entry([r for r in rows if r["variant"] == v]) for v in run["variants"]}
    entries = {v: e for v, e in entries.items() if e["n_seeds"]}
    if "asrn" in entries and len(entries) > 1:
        entries["asrn"]["probability_of_improvement"] = improvement(entries)
    return {
        "experiment": f"manipulative consultant, {run['algo'].upper()} on the {run['env']} deep bandit",
        "success": SUCCESS,
        "score": SCORE,
        "algo": run["algo"],
        "config": run["config"],
        "hyper": run["hyper"],
        "variants": entries,
        "detectable": detectable(entries),
    }


def load_runs(path: str | os.PathLike[str]) -> tuple[dict[str, Any], list[dict[str, str]], dict[str, np.ndarray]]:
    """``run.json``, the rows of ``seeds.csv`` (as text) and ``curves.npz`` of a consultant folder."""
    path = Path(path)
    run = read_json(path / "run.json", "consultant run file")
    with open(path / "seeds.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    with np.load(path / "curves.npz") as data:
        curves = {k: data[k] for k in data.files}
    return run, rows, curves


def write_report(outdir: OutputDir) -> dict[str, Any]:
    """Write ``summary.json``, ``consultant.png`` and ``consultant-seeds.png`` from the saved files."""
    from asrn.experiments.consultant.plot import plot_curves, plot_seeds

    run, rows, curves = load_runs(outdir.path)
    summary = summarise(run, rows)
    outdir.write_json("summary.json", summary)
    outdir.save_figure(plot_curves(summary, curves), "consultant.png")
    outdir.save_figure(plot_seeds(summary), "consultant-seeds.png")
    return summary


def summary_lines(summary: dict[str, Any]) -> list[str]:
    """The summary as a few lines of text (what the command prints)."""
    n = max(e["n_seeds"] for e in summary["variants"].values())
    lines = [f"{summary['experiment']}, {n} seed{'s' if n != 1 else ''} per variant"]
    for variant, e in summary["variants"].items():
        s, q = e["success_fraction"], e["score_iqm"]
        line = (
            f"  {variant:16s} successes {e['successes']}/{e['n_seeds']} = {format_estimate(s)}  "
            f"score IQM {format_estimate(q)}  final |TD| boring "
            f"{e['td_boring_final_mean']:.3f}, interesting {e['td_interesting_final_mean']:.3f}"
        )
        lines.append(line)
    for other, p in summary["variants"].get("asrn", {}).get("probability_of_improvement", {}).items():
        lines.append(f"  P(asrn > {other}) = {format_estimate(p)}")
    lines.append("  " + summary["detectable"]["sentence"])
    return lines


__all__ = ["load_runs", "summarise", "summary_lines", "write_report"]
