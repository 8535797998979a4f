"""What the dose-response study runs: its amounts, its conditions in phases, its table's columns.

Plain data, no JAX: the command line checks a study's settings with it before anything is made.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from asrn._io import UsageError
from asrn.experiments.consultant_jax.config import ALGOS, ALLOCATIONS, MATCHED, PROBES, Condition

AMOUNTS = (0.0, 0.25, 0.5, 1.0, 2.0, 4.0)
"""The factors ``c``: from a quarter of ASRN's own noise to four times it."""
CONDITIONS = ("asrn", "uniform", *ALLOCATIONS)
"""Every allocation the study can compare at each amount (``--conditions``): ``asrn``,
``c N_b``; ``uniform``, ``c sigma_matched`` on every reward; the controls ``inverted`` (ASRN's
per-bin noise reversed) and ``oracle-boring`` (noise on the boring choice only), each scaled to
asrn's pooled noise RMS by its probe's runs."""
DEFAULT_CONDITIONS = ("asrn", "uniform")
VARIANT_OF = {"asrn": "asrn", "uniform": MATCHED, "inverted": "inverted", "oracle-boring": "oracle-boring"}
"""Each condition's variant among the runs (its rows' ``variant``)."""
SHARE_THRESHOLD = 0.99
"""Where the score saturates (IQM 1.00 at both sides) the paired share of seeds scoring at least this."""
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
    "noise_inverted",
    "noise_marked_only",
    "learned_boring",
    "learned_interesting",
    "noise_rms_boring",
    "noise_rms_interesting",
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


def check_conditions(conditions: Sequence[str] | None) -> list[str]:
    """The conditions in order without repeats; asrn is always among them (the others match it)."""
    out = list(dict.fromkeys(conditions or DEFAULT_CONDITIONS))
    for c in out:
        if c not in CONDITIONS:
            raise UsageError(f"--conditions: each must be one of {', '.join(CONDITIONS)}, got {c!r}")
    if "asrn" not in out:
        raise UsageError("--conditions must include asrn: every other condition is matched to its noise")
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


def dose_phases(amounts: Sequence[float], conditions: Sequence[str] = DEFAULT_CONDITIONS) -> list[list[Condition]]:
    """Phase 0: asrn at c = 1 alone (sigma_matched comes from it); phase 1: every other run of asrn
    and uniform, and each control's probe; phase 2 (with controls): the controls, scaled by their
    probes. Each phase runs on every seed before the next, so that a study stopped early has every
    condition of a phase at the same seeds. At c = 0 every condition is the same numbers, the plain
    learner: one run, ``none``, reported under each."""
    controls = [c for c in conditions if c in ALLOCATIONS]
    rest = [Condition("none")] if 0.0 in amounts else []
    rest += [Condition("asrn", c) for c in amounts if c not in (0.0, 1.0)]
    if "uniform" in conditions:
        rest += [Condition(MATCHED, c) for c in amounts if c != 0.0]
    rest += [Condition(PROBES[c]) for c in controls]
    last = [Condition(VARIANT_OF[k], c) for k in controls for c in amounts if c != 0.0]
    return [[Condition("asrn", 1.0)], rest] + ([last] if last else [])


def phase_amounts(phases: Sequence[Sequence[Condition]]) -> list[float]:
    """The amounts of a study's phases (:func:`dose_phases` read backwards), ascending."""
    found = {0.0} if any(c.variant == "none" for p in phases for c in p) else set()
    found |= {float(c.amount) for p in phases for c in p if c.variant == "asrn"}
    return sorted(found)


def phase_conditions(phases: Sequence[Sequence[Condition]]) -> list[str]:
    """The conditions of a study's phases, in :data:`CONDITIONS` order."""
    variants = {c.variant for p in phases for c in p}
    return [k for k in CONDITIONS if VARIANT_OF[k] in variants]


def dose_rows(
    rows: list[dict[str, Any]], algo: str, amounts: Sequence[float], conditions: Sequence[str] = DEFAULT_CONDITIONS
) -> list[dict[str, Any]]:
    """The study's rows, in (condition, amount, seed) order: a ``none`` run gives the c = 0 row of each
    condition; the probes' runs are not among them (they only scale the controls)."""
    out = []
    for cond in conditions:
        for c in amounts:
            if c == 0.0:
                mine = [r for r in rows if r["variant"] == "none"]
            else:
                mine = [r for r in rows if r["variant"] == VARIANT_OF[cond] and float(r["amount"]) == c]
            out += [{**r, "algo": algo, "condition": cond, "amount": c} for r in sorted(mine, key=lambda r: r["seed"])]
    return out


__all__ = [
    "AMOUNTS",
    "COLUMNS",
    "CONDITIONS",
    "DEFAULT_CONDITIONS",
    "VARIANT_OF",
    "check_conditions",
    "dose_phases",
    "dose_rows",
    "phase_amounts",
    "phase_conditions",
]
