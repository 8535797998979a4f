"""The cross-check against the SB3 engine's committed runs: the JAX engine's ``none`` (c = 0),
``asrn`` (c = 1) and ``uniform-matched`` (uniform at c = 1) against the SB3 engine's runs of the
same settings, success fractions with Wilson intervals and their difference with Newcombe's
interval. The SB3 folders are read and checked whole before any training starts."""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from asrn._io import UsageError, read_json
from asrn.experiments.consultant_jax.config import ALGOS
from asrn.experiments.dose_response.config import CROSS_VARIANTS, N_RESAMPLES
from asrn.experiments.dose_response.report import read_table


def read_sb3(path: str | os.PathLike[str]) -> dict[str, Any]:
    """An SB3 consultant folder's algorithm, config and rows, each checked (a cell of the columns
    the cross-check reads that is not what it must be is named); refused in one line."""
    path = Path(path)
    shown = f"--compare {os.fspath(path)!r}"
    try:
        run = read_json(path / "run.json", "SB3 consultant run file")
        rows = read_table(path / "seeds.csv")
    except (ValueError, OSError, UnicodeDecodeError, csv.Error) as err:
        raise UsageError(f"{shown}: not a consultant folder ({err})") from None
    if not isinstance(run, dict) or run.get("engine", "sb3") != "sb3" or run.get("experiment") != "consultant":
        raise UsageError(f"{shown}: not an SB3 consultant folder (its run.json)")
    if run.get("algo") not in ALGOS:
        raise UsageError(f"{shown}: run.json's algo must be one of {', '.join(ALGOS)}, got {_short(run.get('algo'))}")
    if not rows:
        raise UsageError(f"{shown}: seeds.csv holds no runs")
    for i, r in enumerate(rows, start=2):
        problem = _bad_row(r)
        if problem:
            raise UsageError(f"{shown}: seeds.csv line {i}: {problem}")
    config = run.get("config", {})
    return {"path": os.fspath(path), "algo": run["algo"], "config": config if isinstance(config, dict) else {},
            "rows": rows}  # fmt: skip


def _bad_row(r: dict[str, Any]) -> str:
    for key in ("seed", "variant", "score", "success"):
        if r.get(key) in (None, ""):
            return f"no {key}"
    try:
        int(r["seed"])
        score = float(r["score"])
    except ValueError:
        return f"seed {_short(r['seed'])} or score {_short(r['score'])} is not a number"
    if not math.isfinite(score):
        return f"score {_short(r['score'])} is not finite"
    if r["success"] not in ("True", "False"):
        return f"success must be True or False, got {_short(r['success'])}"
    return ""


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def newcombe_difference(k1: int, n1: int, k2: int, n2: int) -> dict[str, Any]:
    """``k1/n1 - k2/n2`` with Newcombe's hybrid score interval (from the two Wilson intervals)."""
    from asrn.stats import wilson_interval

    a, b = wilson_interval(k1, n1), wilson_interval(k2, n2)
    d = a.value - b.value
    low = d - math.sqrt((a.value - a.low) ** 2 + (b.high - b.value) ** 2)
    high = d + math.sqrt((a.high - a.value) ** 2 + (b.value - b.low) ** 2)
    return {"value": d, "low": low, "high": high, "method": "newcombe-hybrid-score"}


def cross_check(table: list[dict[str, str]], sb3: list[dict[str, Any]]) -> dict[str, Any]:
    """JAX none (c = 0), asrn (c = 1) and uniform-matched (uniform at c = 1) against the SB3 engine's
    runs of those variants, per algorithm; the SB3 rows of several folders are pooled by (variant,
    seed), a seed counted once."""
    out: dict[str, Any] = {"sources": [s["path"] for s in sb3], "algos": {}}
    pooled: dict[str, dict[tuple[str, int], dict[str, str]]] = {}
    for s in sb3:
        for r in s["rows"]:
            pooled.setdefault(s["algo"], {}).setdefault((r["variant"], int(r["seed"])), r)
    for algo, rows in pooled.items():
        entry = {}
        for variant, condition, amount in CROSS_VARIANTS:
            theirs = [r for (v, _), r in sorted(rows.items()) if v == variant]
            mine = [
                r for r in table if r["algo"] == algo and r["condition"] == condition and float(r["amount"]) == amount
            ]
            if not theirs or not mine:
                continue
            k1, k2 = sum(r["success"] == "True" for r in mine), sum(r["success"] == "True" for r in theirs)
            s1 = np.array([float(r["score"]) for r in mine]).reshape(-1, 1)
            s2 = np.array([float(r["score"]) for r in theirs]).reshape(-1, 1)
            diff = newcombe_difference(k1, len(mine), k2, len(theirs))
            entry[variant] = {
                "jax": _engine_cell(k1, s1),
                "sb3": _engine_cell(k2, s2),
                "jax_minus_sb3": diff,
                "agree": bool(diff["low"] <= 0 <= diff["high"]),
            }
        if entry:
            out["algos"][algo] = entry
    return out


def _engine_cell(successes: int, scores: np.ndarray) -> dict[str, Any]:
    from asrn.stats import stratified_bootstrap_ci, wilson_interval

    n = len(scores)
    return {
        "n_seeds": n,
        "successes": int(successes),
        "success_fraction": wilson_interval(int(successes), n).to_dict(),
        "score_iqm": stratified_bootstrap_ci(scores, n_resamples=N_RESAMPLES).to_dict(),
    }


def cross_markdown(cross: dict[str, Any]) -> str:
    from asrn.stats import format_estimate

    lines = [
        "# Cross-check: the JAX engine against the SB3 engine (consultant settings)",
        "",
        "JAX none is the dose-response's c = 0, JAX asrn its asrn at c = 1, JAX uniform-matched its uniform "
        "at c = 1; SB3 rows from "
        + ", ".join(f"`{p}`" for p in cross["sources"])
        + " (a seed counted once). Success fractions with Wilson 95% intervals; the difference with "
        "Newcombe's hybrid score interval; agree: the difference's interval holds 0.",
        "",
        "| algo | variant | JAX success | SB3 success | JAX - SB3 | agree | JAX score IQM | SB3 score IQM |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for algo, entry in cross["algos"].items():
        for variant, e in entry.items():
            j, s = e["jax"], e["sb3"]
            lines.append(
                f"| {algo} | {variant} | {j['successes']}/{j['n_seeds']} = {format_estimate(j['success_fraction'])} "
                f"| {s['successes']}/{s['n_seeds']} = {format_estimate(s['success_fraction'])} "
                f"| {format_estimate(e['jax_minus_sb3'])} | {'yes' if e['agree'] else 'no'} "
                f"| {format_estimate(j['score_iqm'])} | {format_estimate(s['score_iqm'])} |"
            )
    lines.append("")
    return "\n".join(lines)


__all__ = ["cross_check", "cross_markdown", "newcombe_difference", "read_sb3"]
