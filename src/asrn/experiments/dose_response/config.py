"""What the dose-response study runs: its amounts, its conditions in phases, its table's columns.

Plain data, no JAX: the command line checks a study's settings with it before anything is made.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from asrn._io import UsageError
from asrn.experiments.consultant_jax.config import ALGOS, MATCHED, Condition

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
OUTPUTS = ("run.json", "seeds.csv", "summary.json", "summary.md", "dose-response.png")
CROSS_OUTPUTS = ("cross-check.md", "cross-check.json")
CROSS_VARIANTS = (("none", "asrn", 0.0), ("asrn", "asrn", 1.0), ("uniform-matched", "uniform", 1.0))
"""The SB3 engine's variants and the study's (condition, amount) that is the same treatment."""
SUCCESS = "the final greedy policy picks the interesting choice on more than half of 1000 fresh observations"
N_RESAMPLES = 10000
POI_RESAMPLES = 2000
"""Resamples of the probability of improvement's interval: each compares every pair of seeds
(200 x 200 per resample), so 2000 keep the summary of a 200-seed study to seconds."""


def check_algos(algos: Sequence[str] | None) -> list[str]:
    out = list(dict.fromkeys(algos or ALGOS))
    for a in out:
        if a not in ALGOS:
            raise UsageError(f"--dose-response: algorithm must be one of {', '.join(ALGOS)}, got {a!r}")
    return out


def check_amounts(amounts: Sequence[float]) -> list[float]:
    out = [float(c) for c in amounts]
    if 1.0 not in out or len(set(out)) != len(out):
        raise UsageError("the amounts must be distinct and include 1 (sigma_matched is measured there)")
    for c in out:
        Condition("asrn", c)
    return out


def matched_file(algo: str) -> str:
    return f"{algo}/matched_sigma.json"


def dose_phases(amounts: Sequence[float]) -> list[list[Condition]]:
    """Phase 0: asrn at c = 1 alone (sigma_matched comes from it); phase 1: every other run, so that
    a study stopped early has every condition at the same seeds. At c = 0 asrn and uniform are the
    same numbers (0, 0, 0), the plain learner: one run, ``none``, reported under both."""
    rest = [Condition("none")] if 0.0 in amounts else []
    rest += [Condition("asrn", c) for c in amounts if c not in (0.0, 1.0)]
    rest += [Condition(MATCHED, c) for c in amounts if c != 0.0]
    return [[Condition("asrn", 1.0)], rest]


def phase_amounts(phases: Sequence[Sequence[Condition]]) -> list[float]:
    """The amounts of a study's phases (:func:`dose_phases` read backwards), ascending."""
    found = {0.0} if any(c.variant == "none" for p in phases for c in p) else set()
    found |= {float(c.amount) for p in phases for c in p if c.variant == "asrn"}
    return sorted(found)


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


__all__ = ["AMOUNTS", "COLUMNS", "CONDITIONS", "dose_phases", "dose_rows", "phase_amounts"]
