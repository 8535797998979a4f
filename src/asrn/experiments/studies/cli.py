"""``asrn study many-boring|long-games|changing|rebooted|all [--out DIR --agents N --pulls T --seed S --smoke
--force]`` (``--out`` by default ``results/studies``, as ``asrn reproduce`` writes into ``results``)."""

from __future__ import annotations

import argparse
import time

from asrn._io import UsageError
from asrn._validate import check_seed
from asrn.experiments.studies.config import STUDIES

ALL_STUDIES = (*STUDIES, "rebooted")
"""Every study ``asrn study all`` runs: the three beyond the paper's limits (many boring arms, long
games, changing games) and the rebooted one."""
AGENTS = 1000
"""Agents per run when ``--agents`` is not given."""
SMOKE_AGENTS = 50
"""Agents per run of ``--smoke`` when ``--agents`` is not given (an ``--agents`` given is kept)."""


def register(subparsers) -> None:
    """Add ``asrn study`` to the command line."""
    p = subparsers.add_parser(
        "study",
        help="studies beyond the paper's limits: several boring arms, long games, changing games, rebooted ASRN",
        description=(
            "Run the studies with the compiled simulator and write, per study, DIR/<study>/ (PNG, PDF, "
            "curves.csv, summary.json; rebooted: also agents.csv), then DIR/report.md and DIR/report.html."
        ),
        epilog=(
            "examples:\n"
            "  asrn study all                                # into results/studies\n"
            "  asrn study long-games --agents 200 --out /tmp/long-games\n"
            "  asrn study rebooted --pulls 100000 --out /tmp/rebooted\n"
            "  asrn study all --smoke --out /tmp/studies-smoke   # seconds once compiled; its numbers mean nothing"
        ),
    )
    p.add_argument("study", choices=[*ALL_STUDIES, "all"], help="which study, or all")
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="output folder (default: results/studies; results-smoke/studies with --smoke)",
    )
    p.add_argument(
        "--agents", default=None, metavar="N", help=f"agents per run (default {AGENTS}; --smoke: {SMOKE_AGENTS})"
    )
    p.add_argument(
        "--pulls",
        default=None,
        metavar="T",
        help="rebooted study only: pulls per game (default 1000000; --smoke: 10000)",
    )
    p.add_argument("--seed", default="0", metavar="S", help="root seed, an integer in [0, 2**63) (default 0)")
    p.add_argument(
        "--smoke",
        action="store_true",
        help=(
            "a short run of the same code (50 agents, a tenth of the pulls): seconds once the simulator is "
            "compiled, the first run after an install compiles it first (a minute or two); its numbers mean nothing"
        ),
    )
    p.add_argument("--force", action="store_true", help="replace the files an earlier asrn run wrote in DIR")
    p.set_defaults(func=_main)


def _options(args: argparse.Namespace) -> tuple[int, int]:
    # Not given: the default of the run asked for, --smoke's or the full one's.
    raw = args.agents if args.agents is not None else str(SMOKE_AGENTS if args.smoke else AGENTS)
    try:
        agents = int(raw)
    except ValueError:
        raise UsageError(f"--agents must be an integer >= 1, got {raw!r}") from None
    if agents < 1:
        raise UsageError(f"--agents must be an integer >= 1, got {agents}")
    try:
        seed = check_seed(int(args.seed))
    except ValueError:
        raise UsageError(f"--seed must be an integer in [0, 2**63), got {args.seed!r}") from None
    return agents, seed


def _pulls(args: argparse.Namespace) -> int:
    from asrn.experiments.studies.rebooted import PULLS, SMOKE_PULLS

    if args.pulls is None:
        return SMOKE_PULLS if args.smoke else PULLS
    try:
        pulls = int(args.pulls)
    except ValueError:
        raise UsageError(f"--pulls must be an integer >= 250, got {args.pulls!r}") from None
    if pulls < 250:
        raise UsageError(f"--pulls must be an integer >= 250 (K = T / 50 must fill the 5 bins), got {pulls}")
    return pulls


def _main(args: argparse.Namespace) -> int:
    from asrn._io import OutputDir, locked_dir

    if args.out is not None and not args.out.strip():  # not the default folder, not the current one
        raise UsageError("--out: empty path; name the folder to write into")
    agents, seed = _options(args)
    pulls = _pulls(args)
    studies = list(ALL_STUDIES) if args.study == "all" else [args.study]
    owner = OutputDir(args.out or ("results-smoke/studies" if args.smoke else "results/studies"), force=args.force)
    with locked_dir(owner.path, command=f"asrn study {args.study}"):  # one command at a time writes into DIR
        return _run(owner, studies, agents, seed, pulls, args.smoke)


def _run(owner, studies: list[str], agents: int, seed: int, pulls, smoke: bool) -> int:
    from asrn._io import clean_terminal
    from asrn.experiments.studies.plot import plot_study
    from asrn.experiments.studies.report import write_studies_report
    from asrn.experiments.studies.run import run_study

    names = [f"{s}/{f}" for s in studies for f in ("curves.csv", "summary.json", f"{s}.png", f"{s}.pdf")]
    names += ["rebooted/agents.csv"] if "rebooted" in studies else []
    owner.claim(*names, "report.md", "report.html")
    start = time.perf_counter()
    figures = {}
    for study in studies:
        print(f"{study}: {agents} agents per run, seed {seed}", flush=True)
        if study == "rebooted":
            from asrn.experiments.studies.rebooted import plot_rebooted, run_rebooted

            run_rebooted(
                owner, agents=agents, pulls=pulls, seed=seed, progress=lambda s: print(s, flush=True), smoke=smoke
            )
            figures[study] = plot_rebooted(owner)
            continue
        run_study(study, owner, agents=agents, seed=seed, smoke=smoke, progress=lambda s: print(s, flush=True))
        figures[study] = plot_study(study, owner)
    md, html = write_studies_report(owner, studies, figures)
    print(clean_terminal(f"wrote {md} and {html} in {time.perf_counter() - start:.1f} s"))
    return 0
