"""``asrn reproduce``: every bandit figure of the paper at full scale, with a report.

For each figure asked for, ``DIR/<fig>/`` gets the figure (PNG and PDF), a tidy CSV of the plotted
data (unsmoothed, per pull) and a ``summary.json``; then ``DIR/report.md`` and a self-contained
``DIR/report.html`` put each published outcome (the paper's text and figures) beside the measured one with its
95% interval, for every figure folder found in ``DIR``. ``DIR/reproduce.json`` records the command,
its settings and the wall times.

Outputs (the rules every command follows): the run writes only the files
:func:`asrn.experiments.bandit.figures.planned_files` names, inside ``--out``, and records them
in the folder's list of files asrn wrote (:class:`asrn._io.OutputDir`), and holds the folder's lock
(:class:`asrn._io.DirLock`) while it runs: a second command into the same folder is refused. A file there that asrn did
not write is never replaced, not even with ``--force``; one an earlier run wrote is replaced only
with ``--force``. The experiments themselves live in :mod:`asrn.experiments.bandit`; this module
is the command line only.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from asrn._io import OutputDir, UsageError, clean_terminal, locked_dir
from asrn._validate import check_seed
from asrn.experiments.bandit.figures import NAMES, planned_files, run_figures, write_reproduce_report


def register(subparsers) -> None:
    """Add ``asrn reproduce`` to the command line."""
    p = subparsers.add_parser(
        "reproduce",
        help="reproduce the paper's bandit figures 1-5 (and fig 5 with ASRN) with a report",
        description=(
            "Run the paper's bandit experiments with the fast simulator and write, per figure, "
            "DIR/<fig>/ (PNG, PDF, CSV, summary.json), then DIR/report.md and DIR/report.html, which put "
            "each published outcome beside the measured one with its 95% interval."
        ),
        epilog=(
            "examples:\n"
            "  asrn reproduce all --out results             # what `make reproduce` runs (with --force)\n"
            "  asrn reproduce fig2 fig3 --agents 1000 --out results-x10\n"
            "  asrn reproduce fig5 --grid 10 --out /tmp/fig5-coarse\n"
            "  asrn reproduce --smoke --out /tmp/smoke       # seconds once compiled; its numbers mean nothing"
        ),
    )
    p.add_argument(
        "figures",
        nargs="*",
        metavar="FIGURE",
        help=(
            f"any of {', '.join(NAMES)}, or all (default: all); or consultant alone: the DQN "
            "manipulative-consultant experiment (needs asrn[deep])"
        ),
    )
    p.add_argument("--out", metavar="DIR", help="output folder (default: results; results-smoke with --smoke)")
    p.add_argument("--preset", default="reference", help="reference (default: the published images) or paper")
    p.add_argument("--agents", metavar="N", help="agents of figs 1-3 and per fig-5 cell (default: the paper's)")
    p.add_argument("--seed", default="0", metavar="S", help="root seed, an integer in [0, 2**63) (default 0)")
    p.add_argument("--pulls", metavar="T", help="pulls per agent in every figure (default: each figure's own)")
    p.add_argument("--grid", metavar="G", help="a G x G fig-5 grid over the same ranges (default: the paper's 50 x 50)")
    p.add_argument(
        "--smoke",
        action="store_true",
        help=(
            "a short run of every figure (4 agents, 200 pulls, a 3 x 3 grid): seconds once the simulator is "
            "compiled; the first run after an install compiles it first (a minute or two)"
        ),
    )
    p.add_argument(
        "--published",
        default=None,
        metavar="REFDIR",
        help="folder holding the published Fig5.png: the report then compares fig 5's border with it (default: none)",
    )
    p.add_argument("--force", action="store_true", help="replace the files an earlier asrn run wrote in DIR")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_main)


def _int_option(name: str, text: str | None, minimum: int) -> int | None:
    if text is None:
        return None
    try:
        value = int(text)
    except ValueError:
        raise UsageError(f"--{name} must be an integer >= {minimum}, got {text!r}") from None
    if value < minimum:
        raise UsageError(f"--{name} must be an integer >= {minimum}, got {value}")
    return value


def _seed(text: str) -> int:
    try:
        return check_seed(int(text))
    except ValueError:
        raise UsageError(f"--seed must be an integer in [0, 2**63), got {text!r}") from None


def _figures(names: list[str]) -> list[str]:
    if not names or "all" in names:
        if len(names) > 1:
            raise UsageError("'all' cannot be combined with figure names")
        return list(NAMES)
    unknown = [n for n in names if n not in NAMES]
    if unknown:
        raise UsageError(f"unknown figure {unknown[0]!r}; choose from {', '.join(NAMES)} or all")
    return [n for n in NAMES if n in names]


def _preset(args: argparse.Namespace):
    from asrn.experiments.bandit.config import PRESETS

    if args.preset not in PRESETS:
        raise UsageError(f"unknown preset {args.preset!r}; choose from {', '.join(PRESETS)}")
    preset = PRESETS[args.preset].smoke() if args.smoke else PRESETS[args.preset]
    agents = _int_option("agents", args.agents, 1)
    pulls = _int_option("pulls", args.pulls, 100)
    grid = _int_option("grid", args.grid, 2)
    return preset.scaled(agents=agents, pulls=pulls, grid=grid)


def _published(text: str | None) -> Path | None:
    if text is None:
        return None
    if not text.strip():
        raise UsageError("--published: empty path; name the folder holding the published Fig5.png")
    png = Path(text).resolve() / "Fig5.png"
    if not png.is_file():
        raise UsageError(f"--published {text!r} holds no Fig5.png")
    if png.stat().st_size > 64 * 2**20:
        raise UsageError(f"--published {text!r}: Fig5.png is larger than 64 MiB, not the paper's figure")
    # Read it now, before the run, not after it: a file that is not such an image fails here.
    from asrn.experiments.bandit.published import PUBLISHED_FIG5_GRID, read_heatmap

    rows, _, cols, _, agents = PUBLISHED_FIG5_GRID
    try:
        read_heatmap(png, rows, cols, vmax=agents)
    except Exception as err:  # noqa: BLE001 - image readers raise many kinds; all mean "not that image"
        raise UsageError(f"--published {text!r}: Fig5.png is not a heat map like the paper's fig 5 ({err})") from None
    return png


def _main(args: argparse.Namespace) -> int:
    if args.out is not None and not args.out.strip():  # not the default folder, not the current one
        raise UsageError("--out: empty path; name the folder to write into")
    if args.figures == ["consultant"]:  # the DQN experiment (asrn[deep]) lives in its own module
        from asrn.experiments.consultant import reproduce_consultant

        return reproduce_consultant(Path(args.out or "results"), force=args.force, progress=not args.no_progress)
    figures = _figures(args.figures)
    preset, seed, published = _preset(args), _seed(args.seed), _published(args.published)
    output = OutputDir(args.out or ("results-smoke" if args.smoke else "results"), force=args.force)
    with locked_dir(output.path, command=_command(args)):  # one command at a time writes into DIR
        timings, md, html = _run(args, output, figures, preset, seed, published)
    total, compiling = timings["total"], timings["compile"]
    done = (
        f"asrn reproduce: {', '.join(figures)} in {total:.1f} s ({compiling:.1f} s compile, {total - compiling:.1f} s "
        f"running) -> {os.fspath(md)}, {os.fspath(html)}"
    )
    print(clean_terminal(done))
    return 0


def _run(args: argparse.Namespace, output: OutputDir, figures: list[str], preset, seed: int, published: Path | None):
    files = planned_files(figures, output.path)
    output.claim(*files)
    try:
        timings = run_figures(preset, figures, output.path, seed, progress=not args.no_progress)
        import numba

        record = {
            "command": _command(args),
            "figures": figures,
            "preset": preset.to_dict(),
            "seed": seed,
            "threads": numba.get_num_threads(),
            "published_fig5": None if published is None else os.fspath(published),
            "wall_time_s": timings,
        }
        output.write_json("reproduce.json", record)
        md, html = write_reproduce_report(output.path)
    finally:  # the list names what was written (claim() listed it ahead, for a run killed outright)
        output.settle()
    return timings, md, html


def _command(args: argparse.Namespace) -> str:
    parts = ["asrn reproduce", *args.figures, "--preset", args.preset]
    if args.out is not None:
        parts += ["--out", os.fspath(args.out)]
    for name in ("agents", "seed", "pulls", "grid", "published"):
        if getattr(args, name) is not None:
            parts += [f"--{name}", str(getattr(args, name))]
    flags = [f"--{f}" for f in ("smoke", "force") if getattr(args, f)]
    return " ".join(parts + flags)
