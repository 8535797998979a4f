"""The ``probe`` experiment: the one for trying sweeps out.

A synthetic unit of work that draws a few normal numbers from its seed, optionally sleeps, and
optionally fails (raises) or crashes (ends its process) on chosen seeds. It runs in
milliseconds and needs nothing beyond numpy, so it exercises every part of a sweep (resume after
an interrupt, failed units, crashed workers, the process and Ray backends, the report) without
waiting for a learner. Try a sweep with it first::

    # probe.toml
    experiment = "probe"
    seeds = { start = 0, count = 20 }

    [params]
    sleep = 0.05

    [grid]
    loc = [0.0, 1.0]

and ``asrn sweep probe.toml --out runs/probe`` (interrupt it, then add ``--resume``).

The sweep tests run it too. Importing the module registers it; the registry imports it when the
name ``probe`` is looked up, so worker processes find it by name.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np

from asrn._validate import check_int, check_real
from asrn.experiments.registry import Experiment, Scalar, register_experiment


@dataclass(frozen=True)
class ProbeParams:
    """A synthetic unit of work for exercising sweeps."""

    loc: float = 0.0
    """Mean of the drawn numbers."""
    scale: float = 1.0
    """Standard deviation of the drawn numbers."""
    draws: int = 10
    """How many numbers to draw."""
    sleep: float = 0.0
    """Seconds to sleep before returning (to make a unit slow)."""
    fail_seed: int = -1
    """Raise ``RuntimeError`` when the unit's seed equals this (-1: never)."""
    crash_seed: int = -1
    """End the worker process abruptly (``os._exit``) when the unit's seed equals this (-1: never),
    as a crash in native code or the out-of-memory killer would."""
    label: str = ""
    """A free text parameter (to test text columns)."""

    def __post_init__(self) -> None:
        check_real("loc", self.loc)
        check_real("scale", self.scale, low=0.0)
        check_int("draws", self.draws, minimum=1)
        check_real("sleep", self.sleep, low=0.0, high=3600.0)
        check_int("fail_seed", self.fail_seed, minimum=-1)
        check_int("crash_seed", self.crash_seed, minimum=-1)


def run_probe(params: ProbeParams, seed: int | np.random.SeedSequence) -> dict[str, Scalar]:
    """Draw ``draws`` numbers ``Normal(loc, scale^2)`` from the seed; fail, crash or sleep as asked."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    if params.fail_seed >= 0 and ss.entropy == params.fail_seed:
        raise RuntimeError(f"probe asked to fail on seed {params.fail_seed}")
    if params.crash_seed >= 0 and ss.entropy == params.crash_seed:
        os._exit(70)
    if params.sleep > 0:
        time.sleep(params.sleep)
    x = params.loc + params.scale * np.random.default_rng(ss).standard_normal(params.draws)
    return {"mean": float(x.mean()), "first": float(x[0]), "positive": bool(x[0] > 0), "n": params.draws}


EXPERIMENT = register_experiment(
    Experiment(
        name="probe",
        params_class=ProbeParams,
        run=run_probe,
        description="synthetic seeded draws, optional sleep and failure: for trying sweeps out",
    )
)
"""The registered experiment."""
