"""Driver overhead of a sweep: many trivial ``probe`` units on a process pool, then a resume that
finds every unit finished (reading and checking each unit file's digest).

    python benchmarks/bench_sweep_overhead.py [--units 1000] [--workers 2] [--rounds 3]

Prints the wall time of each round; a unit of real work (tens of milliseconds or more) dwarfs the
per-unit overhead shown here. To compare two versions, run it from each tree, alternating.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--units", type=int, default=1000, help="units (2 cells x units/2 seeds)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()

    import asrn
    from asrn.sweep import parse_spec, run_sweep

    spec = parse_spec({"experiment": "probe", "seeds": {"count": args.units // 2}, "grid": {"loc": [0.0, 1.0]}})
    print(f"asrn {asrn.__version__} from {os.path.dirname(asrn.__file__)}; load {os.getloadavg()[0]:.2f}")
    for r in range(args.rounds):
        root = Path(tempfile.mkdtemp())
        try:
            start = time.perf_counter()
            run_sweep(spec, root / "out", workers=args.workers, progress=False)
            ran = time.perf_counter() - start
            start = time.perf_counter()
            run_sweep(spec, root / "out", workers=args.workers, progress=False, resume=True)
            resumed = time.perf_counter() - start
        finally:
            shutil.rmtree(root)
        print(
            f"round {r}: {2 * (args.units // 2)} units run in {ran:.2f} s ({ran / args.units * 1e3:.2f} ms/unit), "
            f"resumed with all finished in {resumed:.2f} s"
        )


if __name__ == "__main__":
    main()
