"""The compiled bandit simulator of two source trees, back to back in one run, one thread.

    python benchmarks/bench_kernel_ab.py OLD_SRC [NEW_SRC] [--rounds 3]

``OLD_SRC`` is the ``src`` folder of another checkout (``git worktree add /tmp/old fa22065``, then
``/tmp/old/src``); ``NEW_SRC`` defaults to this checkout's. Each round times fig 2's bandit
(1000 agents x 10000 pulls) and a long game on it (200 agents x 100000 pulls), ASRN off and on, in
a fresh process per tree, numba on one thread and its compile excluded (one warm-up call); each
figure is the best of ``--repeats`` calls, in agent-steps per CPU-second. The last lines give the
medians over the rounds and the ratios new / old. CPU time, one thread, best of several: the
figures least moved by other work. ``--compile`` also gives each tree's warm-up calls with an empty
numba cache (wall seconds, ASRN off and on: numba compiling the kernel), each child then compiling
from scratch.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

_CHILD = r"""
import json, time, numba
numba.set_num_threads(1)
from asrn.learners.fast import simulate
from asrn.learners.tabular import TabularConfig
from asrn.envs.bandit import BanditArms
from asrn.scheme import ASRNConfig
arms = BanditArms(mu_left=0.0, sigma_left=0.0, mu_right=1.0, sigma_right=10.0)
cfg = TabularConfig(alpha=0.1, gamma=0.9, epsilon=1.0, epsilon_decay=0.999)
out, first = {}, 0.0
for size, agents, pulls in (("fig2", 1000, 10000), ("long", 200, 100000)):
    for name, asrn in (("off", None), ("on", ASRNConfig(calibration=pulls // 10))):
        t = time.perf_counter()
        simulate(cfg, arms, 10, 200, seed=0, asrn=asrn)  # compiles on its first call, or loads the cache
        first += time.perf_counter() - t
        best = float("inf")
        for _ in range(REPEATS):
            t = time.process_time()
            simulate(cfg, arms, agents, pulls, seed=1, asrn=asrn)
            best = min(best, time.process_time() - t)
        out[f"{size} {name}"] = agents * pulls / best / 1e6
if COLD:
    out["compile s"] = first
print(json.dumps(out))
"""


def _run(src: Path, repeats: int, cold: bool) -> dict[str, float]:
    env_cmd = [sys.executable, "-c", f"REPEATS = {repeats}\nCOLD = {cold}\n" + _CHILD]
    with tempfile.TemporaryDirectory() as cache:
        env = {"PYTHONPATH": str(src), "PATH": ""} | ({"NUMBA_CACHE_DIR": cache} if cold else {})
        proc = subprocess.run(env_cmd, env=env, capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", type=Path, help="src folder of the other tree")
    parser.add_argument("new", type=Path, nargs="?", default=Path(__file__).resolve().parents[1] / "src")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=5, help="calls per figure, the best kept")
    parser.add_argument("--compile", action="store_true", help="also time each tree's first call, cache empty")
    args = parser.parse_args()
    results: dict[str, list[dict[str, float]]] = {"old": [], "new": []}
    for k in range(args.rounds):
        for label, src in (("old", args.old), ("new", args.new)):
            r = _run(src, args.repeats, args.compile)
            results[label].append(r)
            print(f"round {k + 1} {label}: " + _line(r))
    medians = {
        label: {key: statistics.median(r[key] for r in rows) for key in rows[0]} for label, rows in results.items()
    }
    for label, m in medians.items():
        print(f"median {label}: " + _line(m))
    ratios = ", ".join(f"{key} {medians['new'][key] / medians['old'][key]:.3f}" for key in medians["new"])
    print(f"new / old: {ratios}")


def _line(r: dict[str, float]) -> str:
    figures = ", ".join(f"{key} {value:.1f}" for key, value in r.items())
    return f"{figures} (M agent-steps per CPU-second, ASRN off / on; fig2 1000 x 10000, long 200 x 100000)"


if __name__ == "__main__":
    main()
