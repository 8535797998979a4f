"""Wall time of one sweep spec on each backend, and whether their tables are identical.

Runs the spec into fresh directories with the local pool at each ``--workers`` count and, with
``--ray``, on a local Ray cluster of the largest count; prints the wall time of each (Ray's
includes starting the cluster) and compares every ``results.csv`` byte for byte with the first.

    python benchmarks/bench_sweep.py examples/sweeps/fig5-small.toml [--workers 1 2] [--ray]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("spec", help="a sweep spec (TOML)")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="local pool sizes to time")
    parser.add_argument("--ray", action="store_true", help="also time the Ray backend")
    args = parser.parse_args(argv)

    from asrn.sweep import load_spec, run_sweep

    spec = load_spec(args.spec)
    runs = [("local", w) for w in args.workers] + ([("ray", max(args.workers))] if args.ray else [])
    print(f"{args.spec}: {spec.n_cells} cells x {len(spec.seeds)} seeds = {spec.n_cells * len(spec.seeds)} units")
    reference = None
    with tempfile.TemporaryDirectory() as tmp:
        for backend, workers in runs:
            out = Path(tmp) / f"{backend}{workers}"
            start = time.perf_counter()
            summary = run_sweep(spec, out, workers=workers, backend=backend, progress=False)
            seconds = time.perf_counter() - start
            table = (out / "results.csv").read_bytes()
            reference = table if reference is None else reference
            same = "identical" if table == reference else "DIFFERENT"
            print(
                f"  {backend:5s} workers={workers}: {seconds:7.2f} s, {summary.total / seconds:7.1f} units/s, "
                f"{summary.failed} failed, table {same}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
