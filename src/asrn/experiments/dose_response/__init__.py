"""The dose-response study: is it the adaptivity of ASRN's noise, or its amount?

For each algorithm (DQN, PPO, at the SB3 engine's consultant settings) and each factor ``c`` in
the amounts (default :data:`AMOUNTS`), conditions that add the same average noise to the rewards
and differ only in its allocation:

- ``asrn``: ASRN's noise times ``c``, ``Normal(r, (c N_b)^2)`` with ``b`` the bin of the update;
- ``uniform``: one sigma for every reward, ``c * sigma_matched``, applied where and when ASRN
  applies its noise (after the same calibration), with ``sigma_matched`` the RMS of the noise ASRN
  added at ``c = 1``, pooled over that algorithm's every seed (recorded with its source in
  ``DIR/<algo>/matched_sigma.json``);
- the allocation controls (``--conditions``, DQN): ``inverted``, ASRN's per-bin noise in reverse
  bin order (most noise where ``|TD|`` is largest), and ``oracle-boring``, one sigma on the boring
  choice's learned transitions and none on the interesting choice's. Each is scaled to asrn's
  pooled noise RMS at ``c = 1`` by a factor measured on a probe run of the same allocation on
  every seed (recorded as ``factors`` in ``matched_sigma.json``; the probes are no rows).

At ``c = 0`` every condition is the plain learner (``none``): one run per seed, reported under
each condition. Every (condition, amount) runs the same seeds (common random numbers: a seed's
runs share their environment and agent draws until the noise starts), so the differences are
paired over seeds. Every run logs the noise RMS it put on each choice's rewards.

``asrn consultant --engine jax --dose-response [dqn ppo] --seeds 200 --out DIR`` writes::

    DIR/<algo>/manifest.json, DIR/<algo>/chunks/*   the finished chunks (resumable; asrn.jax.runner)
    DIR/<algo>/matched_sigma.json                   sigma_matched, the controls' factors, their source
    DIR/seeds.csv        one row per (algo, condition, amount, seed)
    DIR/run.json         every setting: the agent configs, scheme and env params, versions, sigma_matched
    DIR/summary.json     per algo / condition / amount: success fraction (Wilson 95%), share of seeds
                         scoring >= 0.99, score IQM (stratified bootstrap), realised noise RMS (all, and
                         per choice); per algo: the paired comparisons (asrn against each other
                         condition at each amount, each condition against none), Holm-adjusted
    DIR/summary.md       the same as tables
    DIR/dose-response.png  success and score IQM against c, one column per algo

With ``--compare SB3_DIR ...`` it also writes ``cross-check.md`` / ``cross-check.json``
(:mod:`~asrn.experiments.dose_response.crosscheck`). ``--report-only`` rewrites every file but the
chunks from the chunks on disk, computing nothing.

- :mod:`~asrn.experiments.dose_response.config`: the amounts, the phases, the table's columns;
- :mod:`~asrn.experiments.dose_response.run`: the study and its files;
- :mod:`~asrn.experiments.dose_response.report` and :mod:`~asrn.experiments.dose_response.plot`:
  the summary and the figure, from the saved files alone;
- :mod:`~asrn.experiments.dose_response.crosscheck`: against the SB3 engine's runs;
- :mod:`~asrn.experiments.dose_response.cli`: its command line.

Importing this package imports no JAX.
"""

from asrn.experiments.dose_response.config import AMOUNTS, CONDITIONS, DEFAULT_CONDITIONS, dose_phases

__all__ = ["AMOUNTS", "CONDITIONS", "DEFAULT_CONDITIONS", "dose_phases"]
