"""``asrn sweep SPEC.toml --out DIR``: run (or resume) a sweep."""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sweep",
        help="run a grid of settings x seeds from a TOML spec, resumably, locally or on Ray",
        description=(
            "Run every (cell, seed) unit of a sweep spec. Each finished unit is written at once to "
            "DIR/units/; DIR/results.csv (one row per unit) and DIR/manifest.json are written at the "
            "end. Exit status 1 when some unit failed."
        ),
    )
    p.add_argument("spec", nargs="?", help="the sweep spec (TOML)")
    p.add_argument("--out", help="the sweep directory")
    p.add_argument("--workers", type=int, default=None, help="worker processes / Ray CPUs (default: all cores)")
    p.add_argument("--backend", choices=("local", "ray"), default="local", help="process pool (default) or Ray")
    p.add_argument("--address", default=None, help="with --backend ray: join this cluster (e.g. auto, HOST:6379)")
    p.add_argument("--resume", action="store_true", help="continue the sweep in DIR; finished units are kept")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--list", action="store_true", help="list the experiments and their parameters, then exit")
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


def _main(args: argparse.Namespace) -> int:
    from asrn._io import UsageError
    from asrn.sweep.runner import run_sweep, summary_line
    from asrn.sweep.spec import load_spec

    if args.list:
        return _list()
    if not args.spec or not args.out:
        raise UsageError("give a spec and --out DIR (or --list)")
    spec = load_spec(args.spec)
    summary = run_sweep(
        spec,
        args.out,
        workers=args.workers,
        backend=args.backend,
        address=args.address,
        resume=args.resume,
        progress=not args.no_progress,
    )
    print(summary_line(summary))
    return 0 if summary.ok else 1
