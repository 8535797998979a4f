"""``asrn sweep FILE.toml --out DIR``: run (or resume) a sweep."""

from __future__ import annotations

import argparse
import errno
import sys

from asrn.sweep.spec import MAX_UNITS


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sweep",
        help="run a grid of settings x seeds from a TOML spec, resumably, locally or on Ray",
        description=(
            "Run every (cell, seed) unit of a sweep spec. Each finished unit is written at once to "
            "DIR/units/; DIR/results.csv (one row per unit) and DIR/manifest.json are written at the "
            "end. Exit status 1 when some unit failed or the directory could not be written, 2 for bad input."
        ),
        epilog=(
            "examples:\n"
            "  asrn sweep --list\n"
            "  asrn sweep --example                         # the example specs shipped with asrn\n"
            "  asrn sweep --example fig5-small              # print one; save it: ... > fig5-small.toml\n"
            "  asrn sweep fig5-small.toml --out runs/fig5-small\n"
            "  asrn sweep fig5-small.toml --out runs/fig5-small --resume   # after an interruption\n"
            "  asrn sweep examples/sweeps/fig5-small.toml --out runs/fig5-small   # in a source checkout\n"
            "  asrn sweep FILE.toml --out DIR --backend ray --address auto\n"
            "  asrn sweep FILE.toml --out DIR --dry-run"
        ),
    )
    p.add_argument("spec", nargs="?", help="the sweep spec (TOML)")
    p.add_argument("--out", metavar="DIR", help="the sweep directory (required, unless --list)")
    p.add_argument("--workers", type=int, default=None, help="worker processes / Ray CPUs (default: all cores)")
    p.add_argument("--backend", choices=("local", "ray"), default="local", help="process pool (default) or Ray")
    p.add_argument(
        "--address",
        default=None,
        help="with --backend ray: join this cluster, e.g. auto or HOST:6379 (default: start a local one)",
    )
    p.add_argument("--resume", action="store_true", help="continue the sweep in DIR; finished units are kept")
    p.add_argument(
        "--max-units",
        type=int,
        default=MAX_UNITS,
        metavar="N",
        help=f"refuse a spec of more than N units, cells x seeds (default {MAX_UNITS})",
    )
    p.add_argument(
        "--dry-run", action="store_true", help="check the spec and DIR, say how many units would run, run nothing"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--list", action="store_true", help="list the experiments and their parameters, then exit")
    p.add_argument(
        "--example",
        nargs="?",
        const="",
        default=None,
        metavar="NAME",
        help="print the example spec NAME shipped with asrn, then exit; alone, list them (default: none)",
    )
    p.set_defaults(func=_main)


def _list() -> int:
    from asrn.experiments.registry import experiment_names, get_experiment

    for name in experiment_names():
        try:
            exp = get_experiment(name)
        except ValueError as err:
            print(f"{name}: unavailable ({err})")
            continue
        print(f"{name}: {exp.description}")
        for key, tp in exp.param_types().items():
            print(f"    {key} ({tp.__name__}, default {exp.defaults()[key]!r})")
    return 0


def _example(name: str) -> int:
    from asrn.sweep.examples import example_names, example_summary, example_text

    if name:
        sys.stdout.write(example_text(name))
        return 0
    for spec in example_names():
        print(f"{spec}: {example_summary(spec)}")
    return 0


def _main(args: argparse.Namespace) -> int:
    from asrn._io import UsageError, clean_terminal
    from asrn.sweep.backends import check_pool
    from asrn.sweep.runner import SweepWriteError, check_run_options, run_sweep, summary_line
    from asrn.sweep.spec import load_spec
    from asrn.sweep.store import check_out_dir

    if args.list:
        return _list()
    if args.example is not None:
        return _example(args.example)
    if not args.spec or args.out is None:
        raise UsageError("give a spec and --out DIR (or --list, or --example)")
    if args.max_units < 1:
        raise UsageError(f"--max-units must be >= 1, got {args.max_units}")
    spec = load_spec(args.spec, max_units=args.max_units)
    check_run_options(args.workers, args.backend, args.address)
    if args.dry_run:
        check_pool(args.workers, spec.n_cells * len(spec.seeds), args.address, spec.exp)
        resuming = check_out_dir(args.out, spec, args.resume)
        n = spec.n_cells * len(spec.seeds)
        what = "resume the sweep in" if resuming else "write"
        print(
            clean_terminal(
                f"spec {args.spec}: {spec.n_cells} cell(s) x {len(spec.seeds)} seed(s) = {n} units of "
                f"{spec.experiment!r}; would {what} {args.out}"
            )
        )
        return 0
    try:
        summary = run_sweep(
            spec,
            args.out,
            workers=args.workers,
            backend=args.backend,
            address=args.address,
            resume=args.resume,
            progress=not args.no_progress,
        )
    except SweepWriteError as err:
        print(f"asrn sweep: error: {err}", file=sys.stderr)
        return 1
    except OSError as err:
        if err.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
            raise UsageError(f"cannot write {args.out!r}: {err.strerror}") from None
        print(clean_terminal(f"asrn sweep: error: {err.strerror or err} ({err.filename or args.out})"), file=sys.stderr)
        return 1
    print(clean_terminal(summary_line(summary)))
    return 0 if summary.ok else 1
