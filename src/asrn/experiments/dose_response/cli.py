"""``asrn consultant --engine jax --dose-response [ALGO ...]``: the dose-response study's command line.

The consultant's options that this study does not take (``--algo``, ``--variant``,
``--noise-timing``, ``--steps``: it names its algorithms and runs its own conditions at the
consultant's settings) are refused, not ignored; it takes ``--conditions``, ``--amounts``,
``--sigma`` (the interesting choice's reward std) and ``--mu-boring`` (the boring choice's reward:
together, a trap for plain DQN at larger values), and
``--loss`` (DQN's TD loss). Everything is checked before anything is created.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

from asrn._io import UsageError
from asrn._validate import check_int
from asrn.experiments.consultant_jax.cli import check_out, cpu_flags, refuse_options, seeds_from_args
from asrn.experiments.dose_response.config import ALGOS, AMOUNTS, check_algos, check_amounts, check_conditions

REFUSED = ("algo", "variant", "noise_timing", "steps")
RUN_OPTIONS = ("seeds", "seed_start", "chunk", "smoke", "conditions", "amounts", "sigma", "mu_boring", "loss")


def main(args: Any) -> int:
    """``asrn consultant --engine jax --dose-response [ALGO ...] --seeds N --out DIR``."""
    from asrn.experiments.consultant_jax.engine import require_jax

    if args.engine != "jax":
        raise UsageError("--dose-response runs on the JAX engine: add --engine jax")
    if getattr(args, "workers", None) not in (None, 1):
        raise UsageError("--workers: the JAX engine trains a chunk's seeds in one program; leave it at 1")
    refuse_options(
        args, REFUSED, "the dose-response study names its algorithms (--dose-response dqn ppo) and runs its own "
        "conditions at the consultant's settings"
    )  # fmt: skip
    out = check_out(args.out)
    report_only = bool(getattr(args, "report_only", False))
    algos = check_algos(args.dose_response or (_algos_on_disk(out) if report_only else ALGOS))
    if report_only:
        refuse_options(args, RUN_OPTIONS, "--report-only reports the chunks in --out as their manifests record them")
        seeds, start, chunk = 1, 0, 1
    else:
        seeds, start = seeds_from_args(args)
        chunk = check_int("--chunk", 50 if args.chunk is None else args.chunk, minimum=1)
    conditions = check_conditions(getattr(args, "conditions", None))
    amounts = check_amounts(AMOUNTS if getattr(args, "amounts", None) is None else args.amounts)
    loss = getattr(args, "loss", None) or "huber"
    if loss != "huber" and "ppo" in algos:
        raise UsageError(f"--loss {loss}: a setting of DQN; run PPO without it (--dose-response dqn)")
    sigma = getattr(args, "sigma", None)
    if sigma is not None and not (sigma >= 0 and sigma < float("inf")):
        raise UsageError(f"--sigma must be a finite number >= 0, got {sigma}")
    mu_boring = getattr(args, "mu_boring", None)
    if mu_boring is not None and not math.isfinite(mu_boring):
        raise UsageError(f"--mu-boring must be a finite number, got {mu_boring}")
    require_jax("the dose-response study")
    cpu_flags()
    from asrn.experiments.dose_response.crosscheck import cross_markdown
    from asrn.experiments.dose_response.report import summary_markdown
    from asrn.experiments.dose_response.run import run_dose_response

    summary = run_dose_response(
        out, algos, seeds, start, chunk, bool(args.smoke), args.force, not args.no_progress,
        compare=args.compare or (), report_only=report_only, amounts=amounts, conditions=conditions,
        sigma=sigma, mu_boring=mu_boring, loss=loss,
    )  # fmt: skip
    print(summary_markdown(summary))
    if "cross_check" in summary:
        print(cross_markdown(summary["cross_check"]))
    print(f"wrote {os.fspath(Path(out) / 'summary.json')}, seeds.csv, summary.md and dose-response.png")
    return 0


def _algos_on_disk(out: str) -> tuple[str, ...]:
    """``--report-only`` without algorithms: those whose studies the folder holds (all, if none)."""
    found = tuple(a for a in ALGOS if (Path(out) / a / "manifest.json").is_file())
    return found or ALGOS


__all__ = ["main"]
