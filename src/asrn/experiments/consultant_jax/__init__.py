"""The manipulative consultant on the JAX engine: every seed of a chunk, every variant, one program.

``asrn consultant --engine jax`` runs the SB3 engine's experiment (:mod:`asrn.experiments.consultant`)
with the JAX agents (:mod:`asrn.jax.dqn`, :mod:`asrn.jax.ppo`) on the JAX deep bandit
(:mod:`asrn.jax.envs`): the seeds of a chunk times the variants form one batch of runs, trained by
one compiled, ``vmap``-ped program, the variant being data (:mod:`asrn.jax.scheme` ``NoiseParams``:
``none`` (0, 0, 0), ``asrn`` (c, 0, 0), ``uniform-matched`` (0, c * sigma_matched, 0), the paper's
``uniform`` (0, 0, 0.1)). It writes the files the SB3 engine writes, so its report and figures are
that engine's (:mod:`asrn.experiments.consultant.report`); its chunks are the engine's resumable
runner's (:mod:`asrn.jax.runner`).

Layout of ``--out DIR``::

    DIR/jax/manifest.json             the study's settings and code, and their digests (a resumed run must match)
    DIR/jax/chunks/p<phase>-<k>.json  one finished chunk: the rows of its (variant, seed) runs
    DIR/jax/chunks/p<phase>-<k>.npz   its TD-loss curves (written before the .json, which marks it done)
    DIR/matched_sigma.json            uniform-matched's sigma, from every asrn run (phase 0), with its source
    DIR/run.json, seeds.csv, curves.npz, summary.json, consultant.png, consultant-seeds.png

Seeds are those the engine takes, ``[0, 2**32)``. Variants the JAX engine does not offer
(``normalized``, ``qrdqn``) and the algorithms it does not have (A2C, SAC, TD3) are refused.

- :mod:`~asrn.experiments.consultant_jax.config`: :class:`JaxConsultantConfig`, the conditions,
  the table's columns;
- :mod:`~asrn.experiments.consultant_jax.engine`: the programs that train a chunk, its rows;
- :mod:`~asrn.experiments.consultant_jax.chunks`: a study in phases on the runner;
- :mod:`~asrn.experiments.consultant_jax.experiment`: ``asrn consultant --engine jax``'s run
  and report;
- :mod:`~asrn.experiments.consultant_jax.sweep`: the sweep entry ``consultant-jax``;
- :mod:`~asrn.experiments.consultant_jax.cli`: its command line.

Importing this package imports no JAX.
"""

from asrn.experiments.consultant_jax.config import (
    ALGOS,
    VARIANTS,
    Condition,
    JaxConsultantConfig,
    check_variants,
)

__all__ = ["ALGOS", "VARIANTS", "Condition", "JaxConsultantConfig", "check_variants"]
