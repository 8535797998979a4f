"""``asrn drive``: run (or resume) the drive's runs into ``--out``, then write its report."""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from asrn._io import OutputDir, clean_terminal, locked_dir
from asrn._validate import check_int, check_seed
from asrn.experiments.deep import check_variant, require_deep
from asrn.experiments.drive.config import DEEP_MODULES, DRIVE_VARIANTS, SMOKE, DriveConfig


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "drive",
        help="the driving experiment (fig 7) on highway-fast-v0, with its controls (needs asrn[deep])",
        description=(
            "DQN on highway-env's highway-fast-v0 (the paper's fig 7, highway-env in place of AirSim) for each "
            "variant and seed: checkpointed every 2000 steps (run the same command again to resume), greedy "
            "evaluations every 5000 steps; then DIR/summary.json, summary.md and the figures."
        ),
        epilog=(
            "examples:\n"
            "  asrn drive --variant none uniform asrn --seeds 3 --steps 30000 --out runs/drive\n"
            "  asrn drive --variant uniform-matched --matched-sigma 0.3153 --seeds 10 --out runs/drive\n"
            "  asrn drive --report-only --out runs/drive       # redraw the report only\n"
            "  asrn drive --smoke --out /tmp/drive-smoke        # seconds; its numbers mean nothing"
        ),
    )
    p.add_argument("--variant", choices=DRIVE_VARIANTS, nargs="+", default=["asrn"], help="variant(s) to run")
    p.add_argument("--seeds", type=int, default=1, metavar="N", help="how many seeds to run (default 1)")
    p.add_argument(
        "--seed-start", type=int, default=0, metavar="S", help="the first seed (default 0): seeds S .. S+N-1"
    )
    p.add_argument(
        "--steps", type=int, default=None, metavar="N", help=f"training steps per run (default {DriveConfig.steps})"
    )
    p.add_argument("--duration", type=int, default=None, metavar="S", help="episode time limit, seconds (default 100)")
    p.add_argument("--noise-timing", choices=("replay", "store"), default="replay", help="ASRN noise timing")
    p.add_argument(
        "--matched-sigma",
        type=float,
        default=None,
        metavar="SIGMA",
        help="sigma of uniform-matched, which needs it; `asrn drive --report-only` prints the asrn runs' "
        "RMS noise (default: none)",
    )
    p.add_argument(
        "--out", required=True, metavar="DIR", help="experiment directory (runs resume from checkpoints in it)"
    )
    p.add_argument("--smoke", action="store_true", help="a seconds-long run of the same code path")
    p.add_argument("--report-only", action="store_true", help="only redraw the CSVs, summary.json and figures")
    p.add_argument("--runs-from", nargs="+", metavar="DIR", default=[],
                   help="also report the runs of these drive folders (drive sweeps' directories, say; "
                   "default: none)")  # fmt: skip
    p.add_argument(
        "--force", action="store_true", help="discard a run in --out of other settings than these and train it afresh"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=main)


def config_from_args(args: argparse.Namespace) -> DriveConfig:
    """The runs' settings: :data:`SMOKE` or the defaults, with the options given."""
    base = SMOKE if args.smoke else DriveConfig()
    overrides: dict[str, Any] = {"noise_timing": args.noise_timing}
    for name in ("steps", "duration", "matched_sigma"):
        if getattr(args, name) is not None:
            overrides[name] = getattr(args, name)
    return replace(base, **overrides)


def main(args: argparse.Namespace) -> int:
    """``asrn drive``, holding the lock of ``--out`` (:func:`asrn._io.locked_dir`) while it runs."""
    require_deep("the drive", DEEP_MODULES)
    check_int("--seeds", args.seeds, minimum=1)
    seeds = [check_seed(args.seed_start + k, "--seed-start + k") for k in range(args.seeds)]
    config = config_from_args(args)
    out = OutputDir(args.out, force=True)
    with locked_dir(out.path, command="asrn drive"):
        return _locked_main(args, out, seeds, config)


def _locked_main(args: argparse.Namespace, out: OutputDir, seeds: list[int], config: DriveConfig) -> int:
    from asrn.experiments.drive.report import REPORT_FILES, print_summary, write_report

    out.own_tree("runs")
    out.claim(*REPORT_FILES)  # a file of the user's there is refused now, not after hours of training
    if not args.report_only:
        from asrn.experiments.drive.run import check_run

        for variant in args.variant:
            check_variant(variant, config, DRIVE_VARIANTS)
            for seed in seeds:
                if not args.force:  # a stale run is refused now, not after the others have trained
                    check_run(out.path, variant, seed, config)
        for variant in args.variant:
            for seed in seeds:
                _run_and_print(variant, seed, out.path, config, not args.no_progress, args.force)
    print_summary(write_report(out, args.runs_from))
    print(clean_terminal(wrote_line(out.path, args.report_only)))
    return 0


def wrote_line(out_dir: Path, report_only: bool = False) -> str:
    """Where ``asrn drive`` wrote: the report's files, and the runs (unless it only reported)."""
    from asrn.experiments.drive.report import REPORT_FILES

    where = os.fspath(out_dir)
    runs = "" if report_only else f"; the runs in {os.fspath(out_dir / 'runs')}{os.sep}"
    return f"asrn drive: wrote {', '.join(REPORT_FILES)} in {where}{runs}"


def _run_and_print(variant: str, seed: int, out_dir: Path, config: DriveConfig, progress: bool, force: bool) -> None:
    from asrn.experiments.drive.run import RunLocked, run_seed

    try:
        res = run_seed(variant, seed, out_dir=out_dir, config=config, progress=progress, force=force)
    except RunLocked as err:
        print(f"{variant} seed {seed}: skipped, {err}")
        return
    print(
        f"{variant} seed {seed}: {res['episodes']} episodes in {res['steps']} steps, final metric "
        f"{res['final_metric']:.2f} s, greedy evaluation {res['eval_mean_seconds']:.2f} s, "
        f"crashes {res['crash_fraction']:.2f} ({res['seconds']:.0f} s)"
    )
    for warning in score_warnings(res, config):
        print(f"  warning: {warning}", file=sys.stderr)


def score_warnings(res: dict, config: DriveConfig) -> list[str]:
    """Why a finished run's scores are not finite numbers (a run too short to have them)."""
    import math

    from asrn.experiments.drive.config import BOX, LAST_EPISODES

    out = []
    if not math.isfinite(res["eval_mean_seconds"]):
        out.append(
            f"no greedy evaluation in {res['steps']} steps (one every {config.eval_every}), so the primary "
            f"score eval_mean_seconds is NaN: give the run --steps >= {config.eval_every}"
        )
    if not math.isfinite(res["final_metric"]):
        out.append(
            f"{res['episodes']} training episodes, fewer than the {LAST_EPISODES + BOX - 1} the paper's metric "
            "needs, so final_metric is NaN"
        )
    return out


__all__ = ["config_from_args", "main", "register", "wrote_line"]
