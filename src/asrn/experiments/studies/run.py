"""Run a study with the compiled simulator; write its tidy ``curves.csv`` and its ``summary.json``.

``summary.json``: ``{"study", "seed", "agents", "learner", "rows": [...]}``, one row per run with
the settings that vary in the study, ``asrn``, ``refit``, ``strategy`` (the label), ``agents``,
``pulls``, ``fraction_best`` (the fraction of agents whose greedy choice after the last pull is
the best arm then, with its 95% Wilson interval) and ``regret`` (the mean regret per pull).
``curves.csv``: per run and per bin of ``stride`` pulls, the fraction of agents whose greedy
choice is the currently best arm, and the mean regret of the arms pulled.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict
from typing import Any

import numpy as np

from asrn._io import OutputDir
from asrn.experiments.studies.config import LEARNER, Run, study_runs
from asrn.learners.fast import FastRun, simulate
from asrn.stats import wilson_interval

CURVE_FIELDS = ["strategy", "asrn", "refit", "pull", "pulls_in_bin", "fraction_best", "mean_regret"]


def run_seed(seed: int, run: Run) -> np.random.SeedSequence:
    """The seed of a run: the study seed and the run's setting (shared by its strategies)."""
    return np.random.SeedSequence(entropy=seed, spawn_key=run.seed_key)


def simulate_run(run: Run, agents: int, seed: int) -> FastRun:
    return simulate(
        LEARNER,
        run.arms,
        agents,
        run.pulls,
        seed=run_seed(seed, run),
        asrn=run.strategy.asrn,
        record="summary",
        stride=run.stride,
        track_best=True,
    )


def summary_row(run: Run, result: FastRun) -> dict[str, Any]:
    agents = result.n_agents
    est = wilson_interval(int(result.final_on_best.sum()), agents)
    return {
        **run.settings,
        "asrn": run.strategy.asrn is not None,
        "refit": run.strategy.refit,
        "strategy": run.strategy.label,
        "agents": agents,
        "pulls": run.pulls,
        "fraction_best": {"value": est.value, "low": est.low, "high": est.high},
        "regret": float(result.regret_sum.sum() / (agents * run.pulls)),
    }


def curve_rows(run: Run, result: FastRun) -> list[dict[str, Any]]:
    common = {**run.settings, "strategy": run.strategy.label, "asrn": run.strategy.asrn is not None}
    common["refit"] = run.strategy.refit
    rows = []
    for b, (n, frac, regret) in enumerate(zip(result.bin_pulls, result.fraction_best, result.mean_regret, strict=True)):
        rows.append(
            {**common, "pull": b * run.stride, "pulls_in_bin": int(n), "fraction_best": frac, "mean_regret": regret}
        )
    return rows


def run_study(
    study: str,
    owner: OutputDir,
    agents: int = 1000,
    seed: int = 0,
    smoke: bool = False,
    progress: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run every run of ``study``; write ``<study>/curves.csv`` and ``<study>/summary.json``."""
    runs = study_runs(study, smoke)
    owner.claim(f"{study}/curves.csv", f"{study}/summary.json")
    rows, curves = [], []
    for run in runs:
        start = time.perf_counter()
        result = simulate_run(run, agents, seed)
        row = summary_row(run, result)
        rows.append(row)
        curves.extend(curve_rows(run, result))
        f = row["fraction_best"]
        settings = ", ".join(f"{k}={v}" for k, v in run.settings.items())
        progress(
            f"  {study}: {settings}, {run.strategy.label}: fraction on the best arm {f['value']:.3f} "
            f"[{f['low']:.3f}, {f['high']:.3f}] ({time.perf_counter() - start:.1f} s)"
        )
    setting_fields = list(runs[0].settings)
    owner.write_csv(f"{study}/curves.csv", curves, setting_fields + CURVE_FIELDS)
    summary = {"study": study, "seed": seed, "agents": agents, "smoke": smoke, "learner": asdict(LEARNER), "rows": rows}
    owner.write_json(f"{study}/summary.json", summary)
    return summary
