"""``asrn suite``: does ASRN help, hurt, or change nothing on the standard tasks?"""

from __future__ import annotations

import argparse
import os
import time

from asrn._io import OutputDir, UsageError, locked_dir

SMOKE_TASKS = ("Catch-bsuite", "DeepBandit-asrn")
SMOKE_SEEDS = 2
SEEDS = 30
"""Seeds per (task, algo, condition) when ``--seeds`` is absent (:data:`SMOKE_SEEDS` with ``--smoke``)."""


def register(subparsers) -> None:
    """Add ``asrn suite`` to the command line."""
    p = subparsers.add_parser(
        "suite",
        help="the standard suite: DQN and PPO, none / asrn / uniform-matched, on classic control, bsuite, MinAtar",
        description=(
            "Train DQN and PPO on the suite's tasks (classic control, bsuite and its noise and scale variants, "
            "FourRooms, the deep bandit; MinAtar on request) under each condition, the same seeds for every "
            "condition, on the JAX engine (asrn[jax]); write DIR/runs.csv, summary.json, summary.md, "
            "report.html and figures/. Chunks of seeds are written as they finish: rerun the same command "
            "to resume. `--list` prints the task table."
        ),
        epilog=(
            "examples:\n"
            "  asrn suite --list\n"
            "  asrn suite --out results/suite                      # every task but MinAtar, 30 seeds\n"
            "  asrn suite --tasks bsuite CartPole-v1 --algo ppo --seeds 10 --out /tmp/suite-ppo\n"
            "  asrn suite --tasks minatar --seeds 10 --out results/suite-minatar\n"
            "  asrn suite --workers 2 --out results/suite          # chunks on a pool (or --backend ray)\n"
            "  asrn suite --report --out results/suite             # the report of what is done so far\n"
            "  asrn suite --smoke --out /tmp/suite-smoke           # minutes; its numbers mean nothing"
        ),
    )
    p.add_argument("--tasks", nargs="+", metavar="TASK", help="task ids or groups (default: every task but MinAtar)")
    p.add_argument("--algo", nargs="+", default=["dqn", "ppo"], choices=["dqn", "ppo"], help="algorithms")
    p.add_argument("--variant", nargs="+", default=["none", "asrn", "uniform-matched"], metavar="V", help="conditions")
    p.add_argument(
        "--seeds",
        type=int,
        default=None,
        metavar="N",
        help=f"seeds per (task, algo, condition) (default {SEEDS}; --smoke: {SMOKE_SEEDS})",
    )
    p.add_argument("--seed-start", type=int, default=0, metavar="S", help="the first seed: seeds S .. S+N-1")
    p.add_argument("--chunk", type=int, default=10, metavar="C", help="seeds per compiled call and file")
    p.add_argument(
        "--out",
        metavar="DIR",
        help="output folder, where an interrupted suite resumes from "
        "(default results/suite; --smoke: results-smoke/suite)",
    )
    p.add_argument("--workers", type=int, default=1, help="worker processes for the chunks")
    p.add_argument("--backend", choices=["local", "ray"], default="local", help="where chunks run")
    p.add_argument("--address", default=None, help="--backend ray: the cluster to join (default: a local one)")
    p.add_argument(
        "--smoke",
        action="store_true",
        help=f"two small tasks and {SMOKE_SEEDS} seeds unless --tasks or --seeds name others, tiny networks: "
        "its numbers mean nothing",
    )
    p.add_argument("--force", action="store_true", help="discard the runs an earlier call left in --out and start over")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--report",
        action="store_true",
        help="train nothing: write the report from the chunks in --out, of every task and algorithm whose "
        "chunks are all done (the others named)",
    )
    p.add_argument("--list", action="store_true", help="print the task table and exit")
    p.set_defaults(func=_main)


def _list() -> int:
    from asrn.experiments.suite.tasks import SKIPPED, SOURCES, TASKS

    print(f"{'task':30} {'group':13} {'DQN steps':>10} {'PPO steps':>10}  R_ref (source); settings: DQN / PPO")
    for t in TASKS.values():
        ref = "raw returns" if t.r_ref is None else f"{t.r_ref:g} ({t.r_ref_source})"
        print(
            f"{t.id:30} {t.group:13} {t.budget['dqn']:>10} {t.budget['ppo']:>10}  "
            f"{ref}; {t.source['dqn']} / {t.source['ppo']}"
        )
    for name, why in SKIPPED.items():
        print(f"{name:30} not run: {why}")
    print("\nsources:")
    for k, v in SOURCES.items():
        print(f"  {k}: {v}")
    return 0


def _main(args: argparse.Namespace) -> int:
    if args.list:
        return _list()
    if args.out is None:
        args.out = "results-smoke/suite" if args.smoke else "results/suite"
    import importlib.util

    missing = [m for m in ("jax", "flax", "optax", "gymnax") if importlib.util.find_spec(m) is None]
    if missing:
        raise UsageError(f"asrn suite needs {', '.join(missing)}: pip install 'asrn[jax]'")
    from asrn.experiments.suite.run import SuiteConfig, run_suite
    from asrn.sweep.runner import check_run_options

    tasks = list(args.tasks or [])
    seeds = args.seeds
    if seeds is None:
        seeds = SMOKE_SEEDS if args.smoke else SEEDS
    if args.smoke:
        tasks = tasks or list(SMOKE_TASKS)
    try:
        config = SuiteConfig(
            tasks=tuple(tasks),
            algos=tuple(args.algo),
            variants=tuple(args.variant),
            seeds=seeds,
            seed_start=args.seed_start,
            chunk=args.chunk,
            smoke=args.smoke,
            eval_episodes=8 if args.smoke else 32,
            random_episodes=100 if args.smoke else 1000,
            curve_points=6 if args.smoke else 20,
        )
    except ValueError as err:
        raise UsageError(str(err)) from None
    check_run_options(args.workers, args.backend, args.address)
    from asrn.experiments.suite.run import check

    # every refusal before DIR is touched
    check(args.out, config, args.force, args.workers if args.backend == "local" else 1, args.report)
    # The suite's own outputs (runs.csv, the summary, the figures) are made from its chunks alone: a
    # rerun rewrites them, as it resumes the chunks; a file asrn did not write there is refused.
    outdir = OutputDir(args.out, force=True)
    with locked_dir(outdir.path, command="asrn suite"):  # one command at a time writes into DIR
        t0 = time.perf_counter()
        result = run_suite(
            outdir, config, args.force, not args.no_progress, args.workers, args.backend, args.address, args.report
        )
        from asrn.experiments.suite.write import write_outputs

        written = write_outputs(outdir, config, result, time.perf_counter() - t0)
    if result.left_out:
        print(f"left out of the report, some of their chunks not done: {', '.join(result.left_out)}")
    print(
        f"wrote {os.fspath(outdir.path / 'summary.md')} and {len(written) - 1} other files "
        f"into {os.fspath(outdir.path)}"
    )
    return 0


__all__ = ["register"]
