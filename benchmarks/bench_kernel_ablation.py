"""Where ASRN's time goes in the compiled simulator: the kernel with one piece of its work removed.

    python benchmarks/bench_kernel_ablation.py [SRC]

``SRC`` is a ``src`` folder (default this checkout's; another checkout's to profile its kernel).
Each variant is a copy of ``SRC`` whose kernel source has one change, timed in ``--rounds``
processes of its own, the variants in turn (the first compiles, a minute or so; the speed of one
process can differ from the next by a quarter, so the medians are the figures): fig 2's bandit
and learner, 2000 agents x 10000 pulls, ASRN off and on (calibration 1000), best of 3 calls,
agent-steps per wall second on numba's default threads. The variants (their numbers are not ASRN's, only its cost):

- ``as is``: the kernel unchanged;
- ``no noise draw``: the noise normal replaced by 0 (the generator does not move);
- ``bin fixed``: every update's bin is 3, so nothing waits on finding it.

A variant whose change does not apply to ``SRC``'s kernel is reported and skipped.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

_CHILD = r"""
import json, time
from asrn.envs.bandit import BanditArms
from asrn.experiments.bandit import config as bf
from asrn.learners.fast import simulate
from asrn.scheme import ASRNConfig
arms = BanditArms(mu_left=0.0, sigma_left=0.0, mu_right=1.0, sigma_right=10.0)
out = {}
for name, scheme in (("off", None), ("on", ASRNConfig(calibration=1000))):
    simulate(bf.FIG2_LEARNER, arms, 10, 200, asrn=scheme)  # compile
    best = float("inf")
    for seed in range(3):
        start = time.perf_counter()
        simulate(bf.FIG2_LEARNER, arms, 2000, 10000, seed=seed, asrn=scheme)
        best = min(best, time.perf_counter() - start)
    out[name] = 2000 * 10000 / best / 1e6
print(json.dumps(out))
"""

# Each variant: alternative (old, new) replacements in learners/fast/_kernel.py, the first that
# applies is used (the kernel's text before and after the vector bin count).
VARIANTS: dict[str, list[tuple[str, str]]] = {
    "as is": [("", "")],
    "no noise draw": [
        ("z, n0, n1, n2, n3 = normal(s0, s1, s2, s3)", "z, n0, n1, n2, n3 = 0.0, s0, s1, s2, s3"),
        (
            "z, s0, s1, s2, s3 = normal(s0, s1, s2, s3)\n                r_used = r + noise[b] * z",
            "r_used = r + noise[b] * 0.0",
        ),
    ],
    "bin fixed": [
        ("b = count_at_or_below(edges, 0, v, 0xFE) + count_at_or_below(edges, 8, v, 0xFF)", "b = 3"),
        ("for j in range(1, PADDED_EDGES):\n                    b += edges[j] <= v", "b = 3"),
    ],
}


def _variant(src: Path, changes: list[tuple[str, str]], into: Path) -> bool:
    if not (src / "asrn" / "learners" / "fast" / "_kernel.py").is_file():
        raise SystemExit(f"{src} holds no asrn/learners/fast/_kernel.py")
    shutil.copytree(src, into, ignore=shutil.ignore_patterns("__pycache__"))
    kernel = into / "asrn" / "learners" / "fast" / "_kernel.py"
    text = kernel.read_text()
    for old, new in changes:
        if old in text:
            kernel.write_text(text.replace(old, new))
            return True
    return False


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("src", type=Path, nargs="?", default=Path(__file__).resolve().parents[1] / "src")
    parser.add_argument("--rounds", type=int, default=5, help="processes per variant, in turn (default 5)")
    args = parser.parse_args()
    print(f"kernel of {args.src}; load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    with tempfile.TemporaryDirectory() as tmp:
        trees = {}
        for k, (name, changes) in enumerate(VARIANTS.items()):
            tree = Path(tmp) / f"variant{k}" / "src"
            if _variant(args.src, changes, tree):
                trees[name] = tree
            else:
                print(f"  {name}: does not apply to this kernel, skipped")
        rates: dict[str, list[dict[str, float]]] = {name: [] for name in trees}
        for _ in range(args.rounds):
            for name, tree in trees.items():
                # One numba cache per variant: it compiles in its first round only.
                env = {"PYTHONPATH": str(tree), "PATH": "", "NUMBA_CACHE_DIR": str(tree.parent / "cache")}
                proc = subprocess.run(
                    [sys.executable, "-c", _CHILD], env=env, capture_output=True, text=True, check=True
                )
                rates[name].append(json.loads(proc.stdout.strip().splitlines()[-1]))
    for name, rows in rates.items():
        off = sorted(r["off"] for r in rows)
        on = sorted(r["on"] for r in rows)
        print(
            f"  {name}: median ASRN off {statistics.median(off):.1f}, on {statistics.median(on):.1f} M agent-steps/s "
            f"wall (over {len(rows)} processes: off {off[0]:.1f}-{off[-1]:.1f}, on {on[0]:.1f}-{on[-1]:.1f})"
        )
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
