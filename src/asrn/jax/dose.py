"""The dose-response study (SPEC 10): is it the adaptivity of ASRN's noise, or its amount?

For each algorithm (DQN, PPO, at the SB3 engine's consultant settings) and each factor ``c`` in
:data:`AMOUNTS`, two conditions add the same average noise to the rewards and differ only in its
allocation:

- ``asrn``: ASRN's noise times ``c``, ``Normal(r, (c N_b)^2)`` with ``b`` the bin of the update;
- ``uniform``: one sigma for every reward, ``c * sigma_matched``, applied where and when ASRN
  applies its noise (after the same calibration), with ``sigma_matched`` the RMS of the noise ASRN
  added at ``c = 1``, pooled over that algorithm's every seed (SPEC 7; recorded with its source in
  ``DIR/<algo>/matched_sigma.json``).

At ``c = 0`` both are the plain learner (``none``, noise numbers (0, 0, 0)): one run per seed,
reported under both conditions. Every (condition, amount) runs the same seeds
(common random numbers: a seed's runs share their environment and agent draws until the noise
starts), so the asrn - uniform differences are paired over seeds.

``asrn consultant --engine jax --dose-response [dqn ppo] --seeds 200 --out DIR`` writes::

    DIR/<algo>/manifest.json, DIR/<algo>/chunks/*   the finished chunks (resumable; see asrn.jax.experiment)
    DIR/<algo>/matched_sigma.json                   sigma_matched and its source
    DIR/seeds.csv        one row per (algo, condition, amount, seed)
    DIR/run.json         every setting: the agent configs, scheme and env params, versions, sigma_matched
    DIR/summary.json     per algo / condition / amount: success fraction (Wilson 95%), score IQM
                         (stratified bootstrap), realised noise RMS; per algo / amount: asrn - uniform
                         (paired bootstrap over seeds) and P(asrn > uniform)
    DIR/summary.md       the same as a table
    DIR/dose-response.png  success and score IQM against c, one column per algo

With ``--compare SB3_DIR ...`` it also writes ``cross-check.md`` / ``cross-check.json``: the JAX
engine's ``none`` (c = 0), ``asrn`` (c = 1) and ``uniform-matched`` (uniform, c = 1) against the
SB3 engine's committed runs of the same settings: success fractions with Wilson intervals and
their difference with Newcombe's interval.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from asrn._io import OutputDir, UsageError, read_json
from asrn._validate import check_int, check_seed
from asrn.jax.experiment import (
    ALGOS,
    MATCHED,
    Condition,
    Engine,
    JaxConsultantConfig,
    JaxEngine,
    require_jax,
    run_chunks,
)

AMOUNTS = (0.0, 0.25, 0.5, 1.0, 2.0, 4.0)
"""The factors ``c`` of SPEC 10."""
CONDITIONS = ("asrn", "uniform")
COLUMNS = (
    "algo",
    "condition",
    "amount",
    "seed",
    "score",
    "success",
    "td_boring_final",
    "td_interesting_final",
    "interesting_share_final",
    "asrn_noised",
    "asrn_noise_var_sum",
    "asrn_noise_rms",
    "noise_asrn_scale",
    "noise_uniform_sigma",
)
OUTPUTS = ("seeds.csv", "run.json", "summary.json", "summary.md", "dose-response.png")
CROSS_OUTPUTS = ("cross-check.md", "cross-check.json")
CROSS_VARIANTS = (("none", "asrn", 0.0), ("asrn", "asrn", 1.0), ("uniform-matched", "uniform", 1.0))
"""The SB3 engine's variants and the study's (condition, amount) that is the same treatment."""
SUCCESS = "the final greedy policy picks the interesting choice on more than half of 1000 fresh observations"
N_RESAMPLES = 10000
POI_RESAMPLES = 2000
"""Resamples of the probability of improvement's interval: each compares every pair of seeds
(200 x 200 per resample), so 2000 keep the summary of a 200-seed study to seconds."""


def run_dose_response(
    out: str | os.PathLike[str] | OutputDir,
    algos: Sequence[str] = ALGOS,
    seeds: int = 200,
    seed_start: int = 0,
    chunk: int = 50,
    smoke: bool = False,
    force: bool = False,
    progress: bool = True,
    engine: Engine | None = None,
    amounts: Sequence[float] = AMOUNTS,
    compare: Sequence[str | os.PathLike[str]] = (),
    steps: int = 0,
) -> dict[str, Any]:
    """Run (or resume) the study into ``out`` and write its files; returns the summary."""
    algos = list(dict.fromkeys(algos or ALGOS))
    for a in algos:
        if a not in ALGOS:
            raise UsageError(f"--dose-response: algorithm must be one of {', '.join(ALGOS)}, got {a!r}")
    amounts = [float(c) for c in amounts]
    if 1.0 not in amounts or len(set(amounts)) != len(amounts):
        raise UsageError("the amounts must be distinct and include 1 (sigma_matched is measured there)")
    for c in amounts:
        Condition("asrn", c)
    engine = JaxEngine() if engine is None else engine
    outdir = out if isinstance(out, OutputDir) else OutputDir(out, force=True)
    outdir.claim(*OUTPUTS, *(CROSS_OUTPUTS if compare else ()), *(f"{a}/matched_sigma.json" for a in algos))
    sb3 = [_read_sb3(Path(d)) for d in compare]
    rows: list[dict[str, Any]] = []
    record: dict[str, Any] = {"experiment": "dose-response", "amounts": amounts, "algos": {}, "seeds": {}}
    record["seeds"] = {"start": seed_start, "count": seeds}
    for algo in algos:
        config = JaxConsultantConfig(algo=algo, smoke=smoke, chunk=chunk, steps=steps)
        phases = dose_phases(amounts)
        describe = engine.describe(config)
        study = run_chunks(
            outdir, algo, config, phases, seeds, seed_start, force, progress, engine, f"{algo}/matched_sigma.json",
            describe=describe, label=f"dose-response {algo}",
        )  # fmt: skip
        rows += dose_rows(study.rows, algo, amounts)
        record["algos"][algo] = {
            "config": asdict(config),
            "engine": describe,
            "matched_sigma": study.matched,
            "seconds": study.seconds,
            "first_chunk_seconds": study.first_chunk_seconds,
            "code_sha256": study.code_sha256,
        }
    outdir.write_csv("seeds.csv", rows, COLUMNS)
    outdir.write_json("run.json", record)
    table = read_table(outdir.path / "seeds.csv")
    summary = summarise(table, record)
    outdir.write_json("summary.json", summary)
    outdir.write_text("summary.md", summary_markdown(summary))
    outdir.save_figure(plot_dose(summary), "dose-response.png")
    if sb3:
        cross = cross_check(table, sb3)
        outdir.write_json("cross-check.json", cross)
        outdir.write_text("cross-check.md", cross_markdown(cross))
        summary["cross_check"] = cross
    return summary


def dose_phases(amounts: Sequence[float]) -> list[list[Condition]]:
    """Phase 0: asrn at c = 1 alone (sigma_matched comes from it); phase 1: every other run, so that
    a study stopped early has every condition at the same seeds. At c = 0 asrn and uniform are the
    same numbers (0, 0, 0), the plain learner: one run, ``none``, reported under both."""
    rest = [Condition("none")] if 0.0 in amounts else []
    rest += [Condition("asrn", c) for c in amounts if c not in (0.0, 1.0)]
    rest += [Condition(MATCHED, c) for c in amounts if c != 0.0]
    return [[Condition("asrn", 1.0)], rest]


def dose_rows(rows: list[dict[str, Any]], algo: str, amounts: Sequence[float]) -> list[dict[str, Any]]:
    """The study's rows, in (condition, amount, seed) order: a ``none`` run gives the c = 0 row of both."""
    out = []
    for cond in CONDITIONS:
        for c in amounts:
            if c == 0.0:
                mine = [r for r in rows if r["variant"] == "none"]
            else:
                variant = "asrn" if cond == "asrn" else MATCHED
                mine = [r for r in rows if r["variant"] == variant and float(r["amount"]) == c]
            out += [{**r, "algo": algo, "condition": cond, "amount": c} for r in sorted(mine, key=lambda r: r["seed"])]
    return out


def read_table(path: str | os.PathLike[str]) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


# --------------------------------------------------------------------------------------------
# Statistics, from the table alone
# --------------------------------------------------------------------------------------------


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


def plot_dose(summary: dict[str, Any]) -> Any:
    from asrn.experiments.consultant.plot import _pyplot

    plt = _pyplot()
    algos = list(summary["algos"])
    fig, axes = plt.subplots(2, len(algos), figsize=(5.2 * len(algos), 6.4), squeeze=False, sharex=True)
    colours = {"asrn": "tab:red", "uniform": "tab:blue"}
    offsets = {"asrn": -0.06, "uniform": 0.06}
    for j, algo in enumerate(algos):
        s = summary["algos"][algo]
        for i, (metric, label) in enumerate((("success_fraction", "success fraction [95% Wilson]"),
                                             ("score_iqm", "score IQM [95% bootstrap]"))):  # fmt: skip
            ax = axes[i][j]
            for cond in CONDITIONS:
                cells = s["conditions"][cond]
                keys = list(cells)
                x = np.arange(len(keys)) + offsets[cond]
                v = np.array([cells[k][metric]["value"] for k in keys])
                lo = v - np.array([cells[k][metric]["low"] for k in keys])
                hi = np.array([cells[k][metric]["high"] for k in keys]) - v
                name = "asrn: c N_b" if cond == "asrn" else "uniform: c sigma_matched"
                ax.errorbar(x, v, yerr=[lo, hi], fmt="o-", color=colours[cond], capsize=3, label=name, markersize=4)
                ax.set_xticks(np.arange(len(keys)), keys)
            ax.axhline(0.5, color="0.7", linestyle=":", linewidth=1)
            ax.set_ylim(-0.03, 1.03)
            ax.set_ylabel(label, fontsize=9)
            if i == 0:
                n = next(iter(s["conditions"]["asrn"].values()))["n_seeds"]
                ax.set_title(f"{algo.upper()}: {n} seeds per point, sigma_matched {s['sigma_matched']:.2f}", fontsize=9)
            else:
                ax.set_xlabel("amount of noise c")
        axes[0][j].legend(fontsize=8, loc="lower left")
    fig.suptitle("Manipulative consultant: adaptivity or amount? (JAX engine)", fontsize=10)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------------------------
# Cross-check against the SB3 engine's committed runs
# --------------------------------------------------------------------------------------------


def _read_sb3(path: Path) -> dict[str, Any]:
    try:
        run = read_json(path / "run.json", "SB3 consultant run file")
        rows = read_table(path / "seeds.csv")
    except (ValueError, OSError) as err:
        raise UsageError(f"--compare {os.fspath(path)!r}: not a consultant folder ({err})") from None
    if run.get("engine", "sb3") != "sb3" or run.get("experiment") != "consultant":
        raise UsageError(f"--compare {os.fspath(path)!r}: not an SB3 consultant folder")
    return {"path": os.fspath(path), "algo": run["algo"], "config": run.get("config", {}), "rows": rows}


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


# --------------------------------------------------------------------------------------------
# The command
# --------------------------------------------------------------------------------------------


def main(args: Any) -> int:
    """``asrn consultant --engine jax --dose-response [ALGO ...] --seeds N --out DIR``."""
    if args.engine != "jax":
        raise UsageError("--dose-response runs on the JAX engine: add --engine jax")
    if getattr(args, "workers", 1) != 1:
        raise UsageError("--workers: the JAX engine trains a chunk's seeds in one program; leave it at 1")
    for flag, value in (("--sigma", args.sigma), ("--steps", args.steps)):
        if value is not None:
            raise UsageError(f"{flag}: the dose-response study runs at the consultant's settings")
    seeds = check_int("--seeds", args.seeds, minimum=1)
    start = check_seed(args.seed_start, "--seed-start")
    check_seed(start + seeds - 1, "--seed-start + --seeds - 1")
    chunk = check_int("--chunk", 50 if args.chunk is None else args.chunk, minimum=1)
    require_jax()
    summary = run_dose_response(
        OutputDir(args.out, force=True), args.dose_response or ALGOS, seeds, start, chunk, bool(args.smoke),
        args.force, not args.no_progress, compare=args.compare or (),
    )  # fmt: skip
    print(summary_markdown(summary))
    if "cross_check" in summary:
        print(cross_markdown(summary["cross_check"]))
    print(f"wrote {os.fspath(Path(args.out) / 'summary.json')}, seeds.csv, summary.md and dose-response.png")
    return 0


__all__ = ["AMOUNTS", "cross_check", "newcombe_difference", "paired_difference", "run_dose_response", "summarise"]
