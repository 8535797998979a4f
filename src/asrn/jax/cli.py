"""``asrn consultant --engine jax`` and ``--dose-response``: the command line of the JAX engine.

It ties the consultant on the JAX engine (:mod:`asrn.jax.experiment`) and the dose-response study
(:mod:`asrn.jax.dose`), which builds on it; :mod:`asrn.experiments.consultant.cli` imports it
only when one of its options is given, so that importing asrn never imports jax.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from asrn._io import OutputDir, UsageError, read_json
from asrn._validate import check_int, check_seed
from asrn.jax.dose import main as dose_main
from asrn.jax.experiment import check_variants, config_from_args, require_jax, run_consultant_jax


def cpu_flags() -> None:
    """No Eigen thread pool for XLA's CPU kernels, unless ``XLA_FLAGS`` says otherwise; called before
    the first computation (fewer threads waiting on each other on a small machine; PPO's batched QR,
    see :class:`_JaxProgram`). The runs' numbers are the same either way (checked on the
    dose-response's first chunks, DQN and PPO: identical scores and noise sums)."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_multi_thread_eigen" not in flags:
        os.environ["XLA_FLAGS"] = (flags + " --xla_cpu_multi_thread_eigen=false").strip()


def main(args: Any) -> int:
    """``asrn consultant --engine jax ...`` (and ``--dose-response``)."""
    cpu_flags()
    if getattr(args, "dose_response", None) is not None:
        return dose_main(args)
    if args.engine != "jax":
        raise UsageError("--chunk and --compare are options of the JAX engine: add --engine jax")
    if getattr(args, "workers", 1) != 1:
        raise UsageError("--workers: the JAX engine trains a chunk's seeds in one program; leave it at 1")
    if getattr(args, "compare", None):
        raise UsageError("--compare goes with --dose-response")
    variants = check_variants(args.variant)
    config = config_from_args(args)
    seeds = check_int("--seeds", args.seeds, minimum=1)
    start = check_seed(args.seed_start, "--seed-start")
    check_seed(start + seeds - 1, "--seed-start + --seeds - 1")
    require_jax()
    from asrn.experiments.consultant.report import summary_lines

    summary = run_consultant_jax(
        OutputDir(args.out, force=True), config, variants, seeds, start, args.force, not args.no_progress
    )
    print("\n".join(summary_lines(summary)))
    run = read_json(Path(args.out) / "run.json", "consultant run file")
    shown = os.fspath(Path(args.out) / "summary.json")
    print(
        f"{run['unit_seconds']:.0f} s of training in all (every pass; compile included), "
        f"wrote {shown}, consultant.png and consultant-seeds.png"
    )
    return 0
