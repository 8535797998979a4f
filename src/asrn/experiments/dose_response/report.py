"""The dose-response study's statistics, from ``seeds.csv`` and ``run.json`` alone: per algorithm,
condition and amount the success fraction (Wilson 95%), the score's IQM (stratified bootstrap), the
share of seeds scoring at least 0.99, the realised noise RMS overall and on each choice; per
algorithm and amount the paired comparisons of :func:`comparisons` (paired over seeds: Newcombe's
interval and McNemar's test for success, Holm-adjusted over the study's family, the paired
probability of improvement of the scores)."""

from __future__ import annotations

import csv
import math
import os
from typing import Any

import numpy as np

from asrn.experiments.dose_response.config import (
    DEFAULT_CONDITIONS,
    N_RESAMPLES,
    POI_RESAMPLES,
    SHARE_THRESHOLD,
    SUCCESS,
)

ALPHA = 0.05
"""The level of the family's Holm-adjusted tests."""


def read_table(path: str | os.PathLike[str]) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _cell(rows: list[dict[str, str]]) -> dict[str, Any]:
    from asrn.stats import share_at_least, stratified_bootstrap_ci, wilson_interval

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
        "noise_rms_learned": _rms_learned(rows, var),
        "td_boring_final_mean": _mean(rows, "td_boring_final"),
        "td_interesting_final_mean": _mean(rows, "td_interesting_final"),
        "share": share_at_least(scores, SHARE_THRESHOLD).to_dict(),
        "noise_rms_boring": _pooled_rms(rows, "boring"),
        "noise_rms_interesting": _pooled_rms(rows, "interesting"),
    }


def _rms_learned(rows: list[dict[str, str]], var: float) -> float:
    """The noise std's RMS over every learned transition, noised or not (nan: not logged): what
    the allocation controls are matched on."""
    n = 0
    for r in rows:
        for choice in ("boring", "interesting"):
            k = r.get(f"learned_{choice}")
            if k in (None, "", "nan"):
                return math.nan
            n += int(float(k))
    return math.sqrt(var / n) if n else math.nan


def _pooled_rms(rows: list[dict[str, str]], choice: str) -> float:
    """The noise RMS on one choice's learned transitions, pooled over the seeds (nan: not logged)."""
    sq, n = 0.0, 0
    for r in rows:
        learned, rms = r.get(f"learned_{choice}"), r.get(f"noise_rms_{choice}")
        if learned in (None, "", "nan") or rms in (None, "", "nan"):  # older chunks: not logged
            return math.nan
        k = int(float(learned))
        if k:
            sq, n = sq + float(rms) ** 2 * k, n + k
    return math.sqrt(sq / n) if n else math.nan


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


def _paired(rows_x: list[dict[str, str]], rows_y: list[dict[str, str]]) -> tuple[np.ndarray, ...] | None:
    x = {int(r["seed"]): r for r in rows_x}
    y = {int(r["seed"]): r for r in rows_y}
    common = sorted(set(x) & set(y))
    if not common:
        return None
    sx = np.array([float(x[s]["score"]) for s in common])
    sy = np.array([float(y[s]["score"]) for s in common])
    wx = np.array([x[s]["success"] == "True" for s in common])
    wy = np.array([y[s]["success"] == "True" for s in common])
    return sx, sy, wx, wy


def _comparison(rows_x: list[dict[str, str]], rows_y: list[dict[str, str]]) -> dict[str, Any]:
    """``x`` against ``y`` on the seeds both ran (pairs): the paired success difference (Newcombe's
    interval) and McNemar's exact p, the power's detectable difference from the observed
    discordance, the paired probability of improvement of the scores (ties half), the paired
    bootstrap of the score IQM's difference, and the paired share of seeds at >= SHARE_THRESHOLD."""
    from asrn.stats import (
        iqm,
        mcnemar_test,
        newcombe_paired_difference,
        paired_detectable_difference,
        paired_probability_of_improvement,
        paired_share_at_least,
    )

    pairs = _paired(rows_x, rows_y)
    if pairs is None:
        return {}
    sx, sy, wx, wy = pairs
    share = paired_share_at_least(sx, sy, SHARE_THRESHOLD, n_resamples=POI_RESAMPLES)
    return {
        "n_pairs": int(sx.size),
        "discordant": [int(np.sum(wx & ~wy)), int(np.sum(~wx & wy))],
        "success_fraction": newcombe_paired_difference(wx, wy).to_dict(),
        "p_value": mcnemar_test(wx, wy),
        "detectable_difference": paired_detectable_difference(wx, wy),
        "score_iqm": paired_difference(sx, sy, iqm).to_dict(),
        "probability_of_improvement": paired_probability_of_improvement(sx, sy, n_resamples=POI_RESAMPLES).to_dict(),
        "share": {
            "threshold": SHARE_THRESHOLD,
            "x": share.x.to_dict(),
            "y": share.y.to_dict(),
            "difference": share.difference.to_dict(),
            "p_value": share.p_value,
        },
    }


def _verdict(d: dict[str, Any], x: str, y: str) -> str:
    """The success verdict read off the Holm-adjusted McNemar p and the sign of the difference."""
    if d["p_holm"] < ALPHA:
        return f"{x} higher success" if d["success_fraction"]["value"] > 0 else f"{y} higher success"
    return "no resolved success difference"


def _share_verdict(d: dict[str, Any], x: str, y: str) -> str:
    share = d["share"]
    if share["p_holm"] < ALPHA:
        return f"{x} more >= {share['threshold']:g}" if share["difference"]["value"] > 0 else f"{y} more"
    return "no resolved difference"


def comparisons(conditions: list[str], amounts: list[float]) -> list[tuple[str, str, float]]:
    """The family of one algorithm: at every amount c > 0, asrn against each other condition, and
    every condition against no noise (c = 0, where it is the plain learner)."""
    out = []
    for c in amounts:
        if c == 0.0:
            continue
        out += [("asrn", other, c) for other in conditions if other != "asrn"]
        if 0.0 in amounts:
            out += [(cond, "none", c) for cond in conditions]
    return out


def summarise(table: list[dict[str, str]], record: dict[str, Any]) -> dict[str, Any]:
    """``summary.json`` from the rows of ``seeds.csv`` and ``run.json``."""
    from asrn.stats import holm_adjust

    conditions = list(record.get("conditions") or DEFAULT_CONDITIONS)
    out: dict[str, Any] = {
        "experiment": "dose-response: ASRN c * N_b against other allocations of the same noise RMS",
        "success": SUCCESS,
        "score": "per seed: fraction of fresh observations on which the final greedy policy picks the "
        "interesting choice",
        "intervals": "95%: Wilson (success fraction, share), stratified bootstrap (score IQM); paired over seeds: "
        "Newcombe's square-and-add interval (success difference), a percentile bootstrap of pairs (score IQM "
        f"difference, probability of improvement with ties half, {POI_RESAMPLES} resamples)",
        "tests": "McNemar's exact test on the discordant pairs (success; share of scores >= "
        f"{SHARE_THRESHOLD:g}), Holm-adjusted over the study's whole family; a verdict needs an adjusted "
        f"p < {ALPHA:g}. Detectable difference: the smallest true success difference McNemar's test detects "
        "at level 0.05 with power 0.8, given the pairs and their observed discordance",
        "amounts": record["amounts"],
        "conditions": conditions,
        "algos": {},
    }
    family: list[dict[str, Any]] = []
    for algo in record["algos"]:
        mine = [r for r in table if r["algo"] == algo]

        def cell_rows(cond: str, c: float, mine: list[dict[str, str]] = mine) -> list[dict[str, str]]:
            return [r for r in mine if r["condition"] == cond and float(r["amount"]) == c]

        cells: dict[str, dict[str, Any]] = {c: {} for c in conditions}
        for cond in conditions:
            for c in record["amounts"]:
                rows = cell_rows(cond, c)
                if rows:
                    cells[cond][f"{c:g}"] = _cell(rows)
        compared: list[dict[str, Any]] = []
        for x, y, c in comparisons(conditions, record["amounts"]):
            rx, ry = cell_rows(x, c), cell_rows(conditions[0], 0.0) if y == "none" else cell_rows(y, c)
            d = _comparison(rx, ry) if rx and ry else {}
            if d:
                compared.append({"x": x, "y": y, "amount": c, **d})
        family += compared
        matched = record["algos"][algo].get("matched_sigma") or {}
        config = record["algos"][algo]["config"]
        out["algos"][algo] = {
            "sigma_matched": matched.get("matched_sigma"),
            "factors": matched.get("factors") or {},
            "steps": config["steps"],
            "sigma_interesting": config.get("sigma_interesting", 10.0),
            "mu_boring": config.get("mu_boring", 0.0),
            "loss": config.get("loss", "huber") if algo == "dqn" else None,
            "conditions": cells,
            "comparisons": compared,
        }
    p = np.array([[d["p_value"], d["share"]["p_value"]] for d in family], dtype=np.float64).reshape(-1)
    adjusted = holm_adjust(p) if p.size else p
    for i, d in enumerate(family):
        d["p_holm"] = float(adjusted[2 * i])
        d["share"]["p_holm"] = float(adjusted[2 * i + 1])
        d["verdict"] = _verdict(d, d["x"], d["y"])
        d["share_verdict"] = _share_verdict(d, d["x"], d["y"])
    out["family_size"] = int(p.size)
    return out


def _p(p: float) -> str:
    return f"{p:.2g}" if p < 0.01 else f"{p:.3f}"


def summary_markdown(summary: dict[str, Any]) -> str:
    from asrn.stats import format_estimate

    lines = [
        "# Dose-response: success against the amount and the allocation of noise",
        "",
        f"Success: {summary['success']}. Intervals: {summary['intervals']}. Tests: {summary['tests']}; "
        f"the family holds {summary.get('family_size', 0)} tests.",
        "",
    ]
    conditions = summary.get("conditions") or list(DEFAULT_CONDITIONS)
    for algo, s in summary["algos"].items():
        sigma = s["sigma_matched"]
        shown = "n/a" if sigma is None else f"{sigma:.3f}"
        factors = "".join(f"; {k} scale {v:.3f}" for k, v in (s.get("factors") or {}).items())
        lines += [
            f"## {algo.upper()} ({s['steps']} steps, boring reward {s.get('mu_boring', 0.0):g}, "
            f"interesting sigma {s.get('sigma_interesting', 10.0):g}"
            f"{loss_label(s)}; sigma_matched = {shown}{factors})",
            "",
            f"| condition | c | success | score IQM | share >= {SHARE_THRESHOLD:g} | noise RMS per noised / "
            "per learned reward | realised RMS on boring / interesting | seeds |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for cond in conditions:
            for key, a in s["conditions"].get(cond, {}).items():
                lines.append(
                    f"| {cond} | {key} | {format_estimate(a['success_fraction'])} | {format_estimate(a['score_iqm'])} "
                    f"| {format_estimate(a['share'])} | {a['noise_rms']:.2f} / {_num(a.get('noise_rms_learned'))} "
                    f"| {_num(a.get('noise_rms_boring'))} / {_num(a.get('noise_rms_interesting'))} | {a['n_seeds']} |"
                )
        lines += [
            "",
            "| c | x - y | success difference | discordant x / y | McNemar p (Holm) | detectable | "
            f"P(x > y), paired | share >= {SHARE_THRESHOLD:g} difference (Holm p) | verdict |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for d in s["comparisons"]:
            share = d["share"]
            lines.append(
                f"| {d['amount']:g} | {d['x']} - {d['y']} | {format_estimate(d['success_fraction'])} "
                f"| {d['discordant'][0]} / {d['discordant'][1]} | {_p(d['p_value'])} ({_p(d['p_holm'])}) "
                f"| {_num(d['detectable_difference'])} | {format_estimate(d['probability_of_improvement'])} "
                f"| {format_estimate(share['difference'])} ({_p(share['p_holm'])}) | {d['verdict']} |"
            )
        lines.append("")
    return "\n".join(lines)


def loss_label(s: dict[str, Any]) -> str:
    """``", huber loss"`` for DQN (whose TD loss is a setting); nothing for PPO."""
    loss = s.get("loss", "huber")
    return "" if loss is None else f", {loss} loss"


def _num(x: Any) -> str:
    return "n/a" if x is None or not math.isfinite(float(x)) else f"{float(x):.2f}"


__all__ = ["comparisons", "paired_difference", "read_table", "summarise", "summary_markdown"]
