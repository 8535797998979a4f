"""The sweep entry ``consultant-jax``: one (condition, seed) of the consultant on the JAX engine
per unit, for grids over any setting (:mod:`asrn.sweep`). A worker process compiles once per
distinct setting and reuses the program for every unit of it.

Importing it without the ``jax`` extra raises :class:`ModuleNotFoundError` naming it (the
registry says which extra to install). Its seeds are those the JAX engine takes, ``[0, 2**32)``:
a sweep with ``seeding = "common"`` refuses others when it is read (``--dry-run`` included); with
``"independent"`` a unit's key seed is drawn from its :class:`numpy.random.SeedSequence` into
that range.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from asrn._io import UsageError
from asrn._validate import check_real
from asrn.experiments.consultant_jax.chunks import FLOAT32_FIELDS, check_noise, float32_problem
from asrn.experiments.consultant_jax.config import (
    MATCHED,
    ROW_COLUMNS,
    SEED_LIMIT,
    Condition,
    JaxConsultantConfig,
)
from asrn.experiments.consultant_jax.engine import Engine, Program, run_chunk


@dataclass(frozen=True)
class JaxConsultantParams(JaxConsultantConfig):
    """A sweep unit of ``consultant-jax``: the run's settings plus its condition."""

    variant: str = "asrn"
    """``none``, ``uniform``, ``uniform-matched`` (needs ``matched_sigma``) or ``asrn``."""
    amount: float = 1.0
    """The dose ``c``: ASRN's noise times c, uniform-matched's sigma times c."""
    matched_sigma: float = 0.0
    """uniform-matched's sigma (the RMS noise of the asrn runs); 0: not measured (refused)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        try:
            Condition(self.variant, self.amount)
        except UsageError as err:
            raise ValueError(str(err)) from None
        check_real("matched_sigma", self.matched_sigma, low=0.0)
        for name in (*FLOAT32_FIELDS, "matched_sigma"):  # refused when the spec is read, not by every unit
            problem = float32_problem(name, getattr(self, name))
            if problem:
                raise ValueError(problem)
        try:
            check_noise(self, Condition(self.variant, self.amount), self.matched_sigma or None)
        except UsageError as err:
            raise ValueError(str(err)) from None
        if self.variant == MATCHED and not self.matched_sigma > 0:
            raise ValueError("variant 'uniform-matched' needs matched_sigma > 0: the RMS noise of the asrn runs")

    def config(self) -> JaxConsultantConfig:
        names = [f.name for f in dataclasses.fields(JaxConsultantConfig)]
        return JaxConsultantConfig(**{k: getattr(self, k) for k in names})


def key_seed(seed: int | np.random.SeedSequence) -> int:
    """The integer seed of a unit's key: a bare seed as it is (in ``[0, 2**32)``), a sweep's
    SeedSequence (``seeding = "independent"``) drawn into that range."""
    if isinstance(seed, np.random.SeedSequence):
        return int(seed.generate_state(1, np.uint32)[0])
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= int(seed) < SEED_LIMIT:
        raise ValueError(f"the JAX engine takes seeds in [0, 2**32), got {seed!r}")
    return int(seed)


@lru_cache(maxsize=8)
def _unit_program(config: JaxConsultantConfig, engine: Any) -> Program:
    return engine.program(config, 1)


_DEFAULT_ENGINE: Engine | None = None


def run_consultant_jax_unit(
    params: JaxConsultantParams, seed: int | np.random.SeedSequence, engine: Engine | None = None
) -> dict[str, Any]:
    """One (condition, seed) run on the JAX engine: its scalar results (the row ``seeds.csv`` holds)."""
    global _DEFAULT_ENGINE
    if engine is None:
        if _DEFAULT_ENGINE is None:
            from asrn.experiments.consultant_jax.engine import JaxEngine

            _DEFAULT_ENGINE = JaxEngine()
        engine = _DEFAULT_ENGINE
    config = dataclasses.replace(params.config(), chunk=1)
    program = _unit_program(config, engine)
    rows, _ = run_chunk(
        program,
        config,
        [Condition(params.variant, params.amount)],
        np.array([key_seed(seed)], dtype=np.int64),
        params.matched_sigma or None,
    )
    return {k: rows[0][k] for k in ROW_COLUMNS if k not in ("seed", "variant", "amount")}


def _register() -> None:
    from asrn.experiments.consultant_jax.engine import require_jax
    from asrn.experiments.registry import Experiment, register_experiment

    try:
        require_jax("the sweep entry consultant-jax")
    except UsageError as err:  # the registry names the missing extra of an entry that cannot import
        raise ModuleNotFoundError(str(err)) from None

    register_experiment(
        Experiment(
            name="consultant-jax",
            params_class=JaxConsultantParams,
            run=run_consultant_jax_unit,
            description="the manipulative consultant on the JAX engine: DQN/PPO on the deep bandit, "
            "none/uniform/uniform-matched/asrn at any amount",
            success_metrics=(("n_success", "n_runs"),),
            seed_limit=SEED_LIMIT,
        )
    )


_register()

__all__ = ["JaxConsultantParams", "key_seed", "run_consultant_jax_unit"]
