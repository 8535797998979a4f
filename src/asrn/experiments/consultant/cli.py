"""``asrn consultant`` and ``asrn reproduce consultant``."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from asrn._io import UsageError, read_json
from asrn._validate import check_int, check_seed
from asrn.experiments.consultant.config import ALGO_NAMES, ConsultantConfig
from asrn.experiments.deep import VARIANTS, require_deep

DEFAULT_VARIANTS = ("none", "uniform", "asrn")


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "consultant",
        help="the manipulative consultant: a deep learner on the deep broken-armed bandit (needs asrn[deep])",
        description="Train many seeds of each variant on the deep bandit (discrete for dqn/ppo/a2c, continuous "
        "for sac/td3); rerun the same command to resume an interrupted run.",
        epilog=(
            "examples:\n"
            "  asrn consultant --algo dqn --variant none uniform asrn --seeds 20 --out runs/consultant-dqn\n"
            "  asrn consultant --algo dqn --variant none --sigma 0 --seeds 10 --out runs/sanity   # the sanity check\n"
            "  asrn consultant --engine jax --algo ppo --seeds 1000 --out runs/consultant-jax\n"
            "  asrn consultant --engine jax --dose-response dqn --seeds 200 --chunk 25 --out runs/dose\n"
            "  asrn consultant --engine jax --dose-response --report-only --out runs/dose   # redraw from the chunks\n"
            "  asrn consultant --engine jax --dose-response dqn --conditions asrn uniform inverted oracle-boring "
            "--out runs/alloc   # the allocation controls\n"
            "  asrn consultant --smoke --out /tmp/consultant-smoke   # seconds; its numbers mean nothing"
        ),
    )
    # Defaults of None stand for the values the help names, so that an option the user gave can be
    # told from one left alone (--dose-response and --report-only refuse those they do not take).
    p.add_argument("--algo", choices=ALGO_NAMES, default=None, help="the learner (default dqn)")
    p.add_argument("--variant", choices=VARIANTS, nargs="+", default=None,
                   help="variants to run (default: none uniform asrn; qrdqn with dqn only)")  # fmt: skip
    p.add_argument("--seeds", type=int, default=None, metavar="N", help="seeds per variant (default 20)")
    p.add_argument(
        "--seed-start", type=int, default=None, metavar="S", help="the first seed (default 0): seeds S .. S+N-1"
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (an interrupted run resumes from it)")
    p.add_argument("--sigma", type=float, default=None, help="interesting reward std (default 10; 0: the sanity check)")
    p.add_argument(
        "--mu-boring",
        type=float,
        default=None,
        metavar="MU",
        help="boring reward (default 0; nearer the interesting mean 1, a deeper trap for plain DQN)",
    )
    p.add_argument("--steps", type=int, default=None, help="training steps per run (default: the algorithm's)")
    p.add_argument(
        "--noise-timing", choices=("replay", "store"), default=None, help="ASRN noise timing (default replay)"
    )
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--smoke", action="store_true", help="a seconds-long run of the same code path")
    p.add_argument("--force", action="store_true", help="discard the runs an earlier call left in --out and start over")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--engine", choices=("sb3", "jax"), default="sb3",
                   help="sb3: one Stable-Baselines3 process per seed (default); jax: every seed of a chunk in one "
                   "compiled program (dqn/ppo; needs asrn[jax])")  # fmt: skip
    p.add_argument("--chunk", type=int, default=None, help="jax engine: seeds per compiled batch and file (default 50)")
    p.add_argument("--report-only", action="store_true",
                   help="jax engine: rewrite the tables, summary and figures from the chunks in --out, computing "
                   "nothing (the settings are those their manifest records)")  # fmt: skip
    p.add_argument("--dose-response", nargs="*", choices=("dqn", "ppo"), default=None, metavar="ALGO",
                   help="jax engine: the dose-response study (asrn c*N_b vs uniform c*sigma_matched, c in "
                   "0..4) for these algorithms (default: dqn ppo)")  # fmt: skip
    p.add_argument("--conditions", nargs="+", default=None, metavar="C",
                   choices=("asrn", "uniform", "inverted", "oracle-boring"),
                   help="with --dose-response: the allocations compared at each amount (default: asrn uniform; "
                   "the controls inverted and oracle-boring are scaled to asrn's noise RMS)")  # fmt: skip
    p.add_argument(
        "--amounts",
        nargs="+",
        type=float,
        default=None,
        metavar="c",
        help="with --dose-response: the amounts c (default 0 0.25 0.5 1 2 4; 1 must be among them)",
    )
    p.add_argument(
        "--loss",
        choices=("huber", "mse"),
        default=None,
        help="with --dose-response: DQN's TD loss (default huber, as SB3's)",
    )
    p.add_argument("--compare", nargs="+", default=None, metavar="DIR",
                   help="with --dose-response: SB3 consultant folders to cross-check none, asrn against "
                   "(default: none)")  # fmt: skip
    p.set_defaults(func=main)


def config_from_args(args: argparse.Namespace) -> ConsultantConfig:
    overrides: dict[str, Any] = {"algo": args.algo or "dqn", "smoke": bool(args.smoke)}
    overrides["noise_timing"] = args.noise_timing or "replay"
    if args.sigma is not None:
        overrides["sigma_interesting"] = args.sigma
    if getattr(args, "mu_boring", None) is not None:
        overrides["mu_boring"] = args.mu_boring
    if args.steps is not None:
        overrides["steps"] = check_int("--steps", args.steps, minimum=1)
    return ConsultantConfig(**overrides)


def main(args: argparse.Namespace) -> int:
    jax_options = args.dose_response is not None or args.chunk is not None or args.compare or args.report_only
    # the JAX engine's command lines import no JAX until they have checked that the extra is there
    if args.dose_response is not None:
        from asrn.experiments.dose_response.cli import main as dose_main

        return dose_main(args)
    for option in ("conditions", "amounts", "loss"):
        if getattr(args, option, None) is not None:
            raise UsageError(f"--{option} is an option of the dose-response study: add --engine jax --dose-response")
    if args.engine == "jax" or jax_options:
        from asrn.experiments.consultant_jax.cli import main as jax_main

        return jax_main(args)
    from asrn.experiments.consultant.experiment import run_consultant
    from asrn.experiments.consultant.report import summary_lines

    variants = list(args.variant or DEFAULT_VARIANTS)
    _require_deep(variants)
    config = config_from_args(args)
    seeds = check_int("--seeds", 20 if args.seeds is None else args.seeds, minimum=1)
    start = check_seed(0 if args.seed_start is None else args.seed_start, "--seed-start")
    check_seed(start + seeds - 1, "--seed-start + --seeds - 1")
    workers = check_int("--workers", args.workers, minimum=1)
    if args.out is None or not str(args.out).strip():
        raise UsageError("--out: empty path; name the folder to write into")
    summary = run_consultant(args.out, config, variants, seeds, start, args.force, workers, not args.no_progress)
    print("\n".join(summary_lines(summary)))
    seconds = read_json(Path(args.out) / "run.json", "consultant run file")["unit_seconds"]
    shown = os.fspath(Path(args.out) / "summary.json")
    print(f"{seconds:.0f} s of runs in all (every pass); wrote {shown}, consultant.png and consultant-seeds.png")
    return 0


def _require_deep(variants: list[str]) -> None:
    require_deep("the consultant", ("torch", "stable_baselines3") + (("sb3_contrib",) if "qrdqn" in variants else ()))


def reproduce_consultant(out: Path, force: bool = False, progress: bool = True) -> int:
    """``asrn reproduce consultant --out DIR``: DQN, 20 seeds of none/uniform/asrn into ``DIR/consultant``."""
    from asrn.experiments.consultant.experiment import run_consultant
    from asrn.experiments.consultant.report import summary_lines

    _require_deep(list(DEFAULT_VARIANTS))
    target = Path(out) / "consultant"
    summary = run_consultant(target, ConsultantConfig(), DEFAULT_VARIANTS, 20, 0, force, 1, progress)
    print("\n".join(summary_lines(summary)))
    return 0


__all__ = ["DEFAULT_VARIANTS", "config_from_args", "main", "register", "reproduce_consultant"]
