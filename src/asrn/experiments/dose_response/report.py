"""The dose-response study's statistics, from ``seeds.csv`` and ``run.json`` alone: per algorithm,
condition and amount the success fraction (Wilson 95%), the score's IQM (stratified bootstrap) and
the realised noise RMS; per algorithm and amount asrn - uniform (a paired bootstrap over seeds) and
P(asrn > uniform)."""

from __future__ import annotations

import csv
import math
import os
from typing import Any

import numpy as np

from asrn.experiments.dose_response.config import CONDITIONS, N_RESAMPLES, POI_RESAMPLES, SUCCESS


def read_table(path: str | os.PathLike[str]) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _cell(rows: list[dict[str, str]]) -> dict[str, Any]:
    from asrn.stats import stratified_bootstrap_ci, wilson_interval

    scores = np.array([float(r["score"]) for r in rows])
    wins = int(sum(r["success"] == "True" for r in rows))
    noised = sum(int(r["asrn_noised"]) for r in rows)
    var = sum(float(r["asrn_noise_var_sum"]) for r in rows)
    return {
        "n_seeds": len(rows),
        "successes": wins,
        "success_fraction": wilson_interval(wins, len(rows)).to_dict(),
        "score_iqm": stratified_bootstrap_ci(scores.reshape(-1, 1), n_resamples=N_RESAMPLES).to_dict(),
        "score_mean": float(scores.mean()),
        "noise_rms": math.sqrt(var / noised) if noised else 0.0,
        "td_boring_final_mean": _mean(rows, "td_boring_final"),
        "td_interesting_final_mean": _mean(rows, "td_interesting_final"),
    }


def _mean(rows: list[dict[str, str]], key: str) -> float:
    x = np.array([float(r[key]) if r.get(key) not in (None, "") else math.nan for r in rows])
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else math.nan


def paired_difference(a: np.ndarray, b: np.ndarray, statistic: Any, n_resamples: int = N_RESAMPLES, seed: int = 0):
    """``statistic(a) - statistic(b)`` for paired samples (the same seeds), with a percentile
    bootstrap interval that resamples the seeds (pairs kept together)."""
    from asrn.stats import Estimate

    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1 or a.size == 0:
        raise ValueError(f"paired samples must be non-empty 1-D arrays of one shape, got {a.shape} and {b.shape}")
    rng = np.random.default_rng(seed)
    stats = np.empty(n_resamples)
    for start in range(0, n_resamples, 1000):
        m = min(1000, n_resamples - start)
        idx = rng.integers(0, a.size, size=(m, a.size))
        stats[start : start + m] = statistic(a[idx], axis=1) - statistic(b[idx], axis=1)
    low, high = np.quantile(stats, [0.025, 0.975])
    return Estimate(float(statistic(a) - statistic(b)), float(low), float(high), "paired-bootstrap-percentile")


def _difference(asrn: list[dict[str, str]], uniform: list[dict[str, str]]) -> dict[str, Any]:
    from asrn.stats import iqm, probability_of_improvement

    a = {int(r["seed"]): r for r in asrn}
    u = {int(r["seed"]): r for r in uniform}
    common = sorted(set(a) & set(u))
    if not common:
        return {}
    sa = np.array([float(a[s]["score"]) for s in common])
    su = np.array([float(u[s]["score"]) for s in common])
    wa = np.array([a[s]["success"] == "True" for s in common], dtype=np.float64)
    wu = np.array([u[s]["success"] == "True" for s in common], dtype=np.float64)
    success = paired_difference(wa, wu, np.mean)
    score = paired_difference(sa, su, iqm)
    return {
        "n_pairs": len(common),
        "success_fraction": success.to_dict(),
        "score_iqm": score.to_dict(),
        "probability_of_improvement": probability_of_improvement(
            sa, su, n_resamples=POI_RESAMPLES, batch=100
        ).to_dict(),
        "verdict": _verdict(success.to_dict(), "success"),
        "score_verdict": _verdict(score.to_dict(), "score IQM"),
    }


def _verdict(d: dict[str, Any], what: str) -> str:
    if d["low"] > 0:
        return f"asrn higher {what}"
    if d["high"] < 0:
        return f"uniform higher {what}"
    return f"no resolved {what} difference"


def summarise(table: list[dict[str, str]], record: dict[str, Any]) -> dict[str, Any]:
    """``summary.json`` from the rows of ``seeds.csv`` and ``run.json``."""
    out: dict[str, Any] = {
        "experiment": "dose-response: ASRN c * N_b against uniform c * sigma_matched (SPEC 10)",
        "success": SUCCESS,
        "score": "per seed: fraction of fresh observations on which the final greedy policy picks the "
        "interesting choice",
        "intervals": "95%: Wilson (success fraction), stratified bootstrap (score IQM), paired bootstrap over "
        "seeds (asrn - uniform), stratified bootstrap with 2000 resamples (probability of improvement)",
        "amounts": record["amounts"],
        "algos": {},
    }
    for algo in record["algos"]:
        mine = [r for r in table if r["algo"] == algo]
        cells: dict[str, dict[str, Any]] = {c: {} for c in CONDITIONS}
        diffs: dict[str, Any] = {}
        for c in record["amounts"]:
            key = f"{c:g}"
            by = {cond: [r for r in mine if r["condition"] == cond and float(r["amount"]) == c] for cond in CONDITIONS}
            for cond, rows in by.items():
                if rows:
                    cells[cond][key] = _cell(rows)
            if by["asrn"] and by["uniform"]:
                diffs[key] = _difference(by["asrn"], by["uniform"])
        matched = record["algos"][algo].get("matched_sigma") or {}
        out["algos"][algo] = {
            "sigma_matched": matched.get("matched_sigma"),
            "steps": record["algos"][algo]["config"]["steps"],
            "conditions": cells,
            "asrn_minus_uniform": diffs,
        }
    return out


def summary_markdown(summary: dict[str, Any]) -> str:
    from asrn.stats import format_estimate

    lines = [
        "# Dose-response: success against the amount of noise",
        "",
        f"Success: {summary['success']}. Intervals: {summary['intervals']}.",
        "",
    ]
    for algo, s in summary["algos"].items():
        sigma = s["sigma_matched"]
        shown = "n/a" if sigma is None else f"{sigma:.3f}"
        lines += [f"## {algo.upper()} ({s['steps']} steps; sigma_matched = {shown})", ""]
        lines += [
            "| c | asrn success | uniform success | asrn - uniform | asrn score IQM | uniform score IQM "
            "| P(asrn > uniform) | noise RMS asrn / uniform | seeds |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for key, d in s["asrn_minus_uniform"].items():
            a, u = s["conditions"]["asrn"][key], s["conditions"]["uniform"][key]
            lines.append(
                f"| {key} | {format_estimate(a['success_fraction'])} | {format_estimate(u['success_fraction'])} "
                f"| {format_estimate(d['success_fraction'])} | {format_estimate(a['score_iqm'])} "
                f"| {format_estimate(u['score_iqm'])} | {format_estimate(d['probability_of_improvement'])} "
                f"| {a['noise_rms']:.2f} / {u['noise_rms']:.2f} | {a['n_seeds']} |"
            )
        lines.append("")
    return "\n".join(lines)


__all__ = ["paired_difference", "read_table", "summarise", "summary_markdown"]
