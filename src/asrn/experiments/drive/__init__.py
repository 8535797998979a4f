"""The driving experiment (paper fig 7) on highway-env's ``highway-fast-v0``.

The paper trained the AutonomousDrivingCookbook's DQN in AirSim; neither runs here (the simulator
is a large Unreal binary and the cookbook is archived), so the car drives in highway-env instead, with
the DQN settings its documentation gives for ``highway-fast-v0`` (:mod:`~asrn.experiments.drive.config`). Variants
(:mod:`asrn.experiments.deep`): ``none``, ``uniform`` (the paper's sigma 0.1), ``asrn``, and the
controls ``uniform-matched`` and ``normalized``.

Two measures (:mod:`~asrn.experiments.drive.measures`): the paper's, on training episodes (the
longest drive among the last 20 episodes, box-filtered over 30; its final value per run is
``final_metric``), and greedy evaluation, the primary score: every ``eval_every`` steps,
``eval_episodes`` episodes with exploration off on fixed evaluation seeds; a run's
``eval_mean_seconds`` is the mean drive length over its last three evaluations. Per variant
``summary.json`` holds the interquartile mean over seeds of both with a bootstrap interval and, for
``asrn``, the probability of improvement over each other variant (rliable's definitions,
:mod:`asrn.stats`).

Layout of ``--out DIR``::

    DIR/runs/<variant>_s<seed>/episodes.csv      one run's training episodes
    DIR/runs/<variant>_s<seed>/evaluations.csv   its greedy evaluations
    DIR/runs/<variant>_s<seed>/checkpoint/       model (SB3 zip, with the ASRN state as JSON inside),
                                                 replay buffer (npz), state.json (RNG states, logs,
                                                 the run's settings)
    DIR/runs/<variant>_s<seed>/done.json         written when the run has finished (its settings too)
    DIR/episodes.csv, DIR/evaluations.csv        every run in DIR
    DIR/drive.png, DIR/drive-seeds.png, DIR/summary.json, DIR/summary.md   redrawn from the CSV files

The modules, in the consultant's shape:

- :mod:`~asrn.experiments.drive.config`: the variants, the tables' fields, :class:`DriveConfig`,
  :data:`SMOKE`, and which settings determine a run (:func:`~asrn.experiments.drive.config.run_settings`);
- :mod:`~asrn.experiments.drive.run`: one run (:func:`run_seed`; needs the deep extra), resumable,
  refusing a run of other settings (or discarding it with ``force``);
- :mod:`~asrn.experiments.drive.checkpoint`: its checkpoints, plain arrays and JSON;
- :mod:`~asrn.experiments.drive.measures`, :mod:`~asrn.experiments.drive.report` and
  :mod:`~asrn.experiments.drive.plot`: the measures, ``summary.json`` and the figures, from the
  saved files alone;
- :mod:`~asrn.experiments.drive.cli`: ``asrn drive``;
- :mod:`~asrn.experiments.drive.sweep`: the sweep entry ``drive`` (:class:`DriveParams`,
  :func:`run_drive`), whose runs stay inside the sweep's directory.

Importing this package registers the sweep experiment ``drive``; it imports neither torch nor
Stable-Baselines3.
"""

from asrn.experiments.drive import sweep as _sweep  # noqa: F401  (registers the sweep entry)
from asrn.experiments.drive.checkpoint import load_replay_npz, save_replay_npz
from asrn.experiments.drive.cli import register
from asrn.experiments.drive.config import (
    BOX,
    DRIVE_VARIANTS,
    ENV_ID,
    EPISODE_FIELDS,
    EVAL_FIELDS,
    LAST_EPISODES,
    LAST_EVALUATIONS,
    SMOKE,
    TAIL,
    DriveConfig,
)
from asrn.experiments.drive.measures import eval_mean_seconds, mean_curve, metric_curve
from asrn.experiments.drive.report import markdown_table, print_summary, read_runs, summarise, write_report
from asrn.experiments.drive.run import RunLocked, RunSettingsChanged, evaluate, evaluation_seeds, make_env, run_seed
from asrn.experiments.drive.sweep import DriveParams, run_drive

__all__ = [
    "BOX",
    "DRIVE_VARIANTS",
    "ENV_ID",
    "EPISODE_FIELDS",
    "EVAL_FIELDS",
    "LAST_EPISODES",
    "LAST_EVALUATIONS",
    "SMOKE",
    "TAIL",
    "DriveConfig",
    "DriveParams",
    "RunLocked",
    "RunSettingsChanged",
    "eval_mean_seconds",
    "evaluate",
    "evaluation_seeds",
    "load_replay_npz",
    "make_env",
    "markdown_table",
    "mean_curve",
    "metric_curve",
    "print_summary",
    "read_runs",
    "register",
    "run_drive",
    "run_seed",
    "save_replay_npz",
    "summarise",
    "write_report",
]
