"""``asrn consultant --engine jax``: the consultant on the JAX engine from the command line.

:mod:`asrn.experiments.consultant.cli` hands over to :func:`main` when the JAX engine is named (or
one of its options given), and to :mod:`asrn.experiments.dose_response.cli` with ``--dose-response``.
Every option is checked before anything is created; without the ``jax`` extra the command says
so in one line (exit status 2). Importing this module imports no JAX.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from asrn._io import UsageError, read_json
from asrn._validate import check_int
from asrn.experiments.consultant_jax.config import JaxConsultantConfig, check_seeds, check_variants

DEFAULT_VARIANTS = ("none", "uniform", "asrn")
DEFAULT_SEEDS = 20
RUN_OPTIONS = (
    "algo",
    "variant",
    "seeds",
    "seed_start",
    "sigma",
    "mu_boring",
    "steps",
    "noise_timing",
    "chunk",
    "smoke",
)
"""What shapes a run: options ``--report-only`` refuses (the chunks' manifest says what they are)."""


def cpu_flags() -> None:
    """No Eigen thread pool for XLA's CPU kernels, unless ``XLA_FLAGS`` says otherwise; called before
    the first computation (fewer threads waiting on each other on a small machine; PPO's batched QR,
    see :class:`asrn.experiments.consultant_jax.engine._JaxProgram`). The runs' numbers are the same
    either way (checked on the dose-response's first chunks, DQN and PPO: identical scores and noise sums)."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_multi_thread_eigen" not in flags:
        os.environ["XLA_FLAGS"] = (flags + " --xla_cpu_multi_thread_eigen=false").strip()


def option(name: str) -> str:
    return "--" + name.replace("_", "-")


def given(args: Any, names: tuple[str, ...]) -> list[str]:
    """The options among ``names`` the user gave (not left at their default, ``None`` / ``False``)."""
    return [option(n) for n in names if getattr(args, n, None) not in (None, False)]


def refuse_options(args: Any, names: tuple[str, ...], why: str) -> None:
    extra = given(args, names)
    if extra:
        raise UsageError(f"{', '.join(extra)}: {why}")


def config_from_args(args: Any) -> JaxConsultantConfig:
    overrides: dict[str, Any] = {"algo": args.algo or "dqn", "smoke": bool(args.smoke)}
    overrides["noise_timing"] = getattr(args, "noise_timing", None) or "replay"
    if getattr(args, "sigma", None) is not None:
        overrides["sigma_interesting"] = args.sigma
    if getattr(args, "mu_boring", None) is not None:
        overrides["mu_boring"] = args.mu_boring
    if getattr(args, "steps", None) is not None:
        overrides["steps"] = check_int("--steps", args.steps, minimum=1)
    if getattr(args, "chunk", None) is not None:
        overrides["chunk"] = check_int("--chunk", args.chunk, minimum=1)
    return JaxConsultantConfig(**overrides)


def seeds_from_args(args: Any) -> tuple[int, int]:
    seeds = DEFAULT_SEEDS if getattr(args, "seeds", None) is None else args.seeds
    start = 0 if getattr(args, "seed_start", None) is None else args.seed_start
    return check_seeds(seeds, start)


def check_out(out: Any) -> str:
    if out is None or not os.fspath(out).strip():
        raise UsageError("--out: empty path; name the folder to write into")
    return os.fspath(out)


def main(args: Any) -> int:
    """``asrn consultant --engine jax ...``."""
    from asrn.experiments.consultant_jax.engine import require_jax

    if args.engine != "jax":
        raise UsageError("--chunk, --compare and --report-only are options of the JAX engine: add --engine jax")
    if getattr(args, "workers", None) not in (None, 1):
        raise UsageError("--workers: the JAX engine trains a chunk's seeds in one program; leave it at 1")
    if getattr(args, "compare", None):
        raise UsageError("--compare goes with --dose-response")
    out = check_out(args.out)
    report_only = bool(getattr(args, "report_only", False))
    if report_only:
        refuse_options(args, RUN_OPTIONS, "--report-only reports the chunks in --out as their manifest records them")
        config, variants, (seeds, start) = JaxConsultantConfig(), list(DEFAULT_VARIANTS), (1, 0)
    else:
        variants = check_variants(args.variant or DEFAULT_VARIANTS)
        config = config_from_args(args)
        seeds, start = seeds_from_args(args)
    require_jax()
    cpu_flags()
    from asrn.experiments.consultant.report import summary_lines
    from asrn.experiments.consultant_jax.experiment import run_consultant_jax

    summary = run_consultant_jax(
        out, config, variants, seeds, start, args.force, not args.no_progress, report_only=report_only
    )
    print("\n".join(summary_lines(summary)))
    run = read_json(Path(out) / "run.json", "consultant run file")
    shown = os.fspath(Path(out) / "summary.json")
    print(
        f"{run['unit_seconds']:.0f} s of training in all (every pass; compile included), "
        f"wrote {shown}, consultant.png and consultant-seeds.png"
    )
    return 0


__all__ = ["DEFAULT_VARIANTS", "config_from_args", "cpu_flags", "main"]
