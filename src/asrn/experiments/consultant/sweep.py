"""The sweep entry ``consultant``: one (variant, seed) of one algorithm per unit."""

from __future__ import annotations

from typing import Any

import numpy as np

from asrn.experiments.consultant.config import ConsultantParams
from asrn.experiments.registry import Experiment, register_experiment


def run_consultant_unit(params: ConsultantParams, seed: int | np.random.SeedSequence) -> dict[str, Any]:
    """One run of :func:`asrn.experiments.consultant.run.run_unit`: its scalar results."""
    from asrn.experiments.consultant.run import run_unit

    return run_unit(params.config(), params.variant, seed)


register_experiment(
    Experiment(
        name="consultant",
        params_class=ConsultantParams,
        run=run_consultant_unit,
        description="the manipulative consultant: DQN/PPO/A2C/SAC/TD3 on the deep bandit, with the controls",
        success_metrics=(("n_success", "n_runs"),),
    )
)

__all__ = ["run_consultant_unit"]
