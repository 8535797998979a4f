"""The suite's chunks on the sweep's backends (a process pool, Ray): the sweep entry ``suite-chunk``.

A unit is one chunk (:class:`asrn.experiments.suite.run.Chunk`): its parameters name the task,
the algorithm, the condition, the seeds and the suite's settings; the worker trains and scores
it and returns the chunk's record as one JSON string, which the driver writes into ``--out``
(workers never write there, so a pool or a cluster shares nothing but the results). A worker keeps
its compiled programs for the next units of the same task.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from asrn.experiments.registry import Experiment, register_experiment


@dataclass(frozen=True)
class SuiteChunkParams:
    """One chunk of the suite (every field a scalar, as a sweep unit's parameters are)."""

    task: str = "CartPole-v1"
    algo: str = "dqn"
    variant: str = "none"
    index: int = 0
    seeds: str = "0"
    """The chunk's seeds, comma-separated."""
    sigma: float = 0.0
    r_random: float = 0.0
    chunk: int = 10
    smoke: bool = False
    eval_episodes: int = 32
    curve_points: int = 20


def run_suite_chunk(params: SuiteChunkParams, seed: Any = 0) -> dict[str, Any]:
    """Compute one chunk; ``{"record": <the chunk's record as JSON>}``."""
    from asrn.experiments.suite.run import Chunk, SuiteConfig, compute_chunk

    seeds = tuple(int(s) for s in params.seeds.split(","))
    config = SuiteConfig(
        tasks=(params.task,),
        algos=(params.algo,),
        seeds=len(seeds),
        seed_start=seeds[0],
        chunk=params.chunk,
        smoke=params.smoke,
        eval_episodes=params.eval_episodes,
        curve_points=params.curve_points,
    )
    chunk = Chunk(params.task, params.algo, params.variant, params.index, seeds)
    sigma = params.sigma if params.variant == "uniform-matched" else None
    record = compute_chunk(config, chunk, sigma, params.r_random)
    return {"record": json.dumps(record, allow_nan=True)}


register_experiment(
    Experiment(
        "suite-chunk",
        SuiteChunkParams,
        run_suite_chunk,
        "one chunk of seeds of the standard-benchmark suite (asrn suite) on the JAX engine",
    )
)

__all__ = ["SuiteChunkParams", "run_suite_chunk"]
