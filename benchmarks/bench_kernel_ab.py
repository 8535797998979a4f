"""The compiled bandit simulator of two source trees, back to back in one run, one thread.

    python benchmarks/bench_kernel_ab.py OLD_SRC [NEW_SRC] [--rounds 3]

``OLD_SRC`` is the ``src`` folder of another checkout (``git worktree add /tmp/old fa22065``, then
``/tmp/old/src``); ``NEW_SRC`` defaults to this checkout's. Each round times fig 2's bandit
(1000 agents x 10000 pulls, ASRN off and on) in a fresh process per tree, numba on one thread and
its compile excluded (one warm-up call), and prints agent-steps per CPU-second; the last line gives
the medians over the rounds. CPU time, one thread: the figure least moved by other work.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

_CHILD = r"""
import json, time, numba
numba.set_num_threads(1)
from asrn.learners.fast import simulate
from asrn.learners.tabular import TabularConfig
from asrn.envs.bandit import BanditArms
from asrn.scheme import ASRNConfig
arms = BanditArms(mu_left=0.0, sigma_left=0.0, mu_right=1.0, sigma_right=10.0)
cfg, agents, pulls = TabularConfig(alpha=0.1, gamma=0.9, epsilon=1.0, epsilon_decay=0.999), 1000, 10000
out = {}
for name, asrn in (("off", None), ("on", ASRNConfig(calibration=pulls // 10))):
    simulate(cfg, arms, 10, 200, seed=0, asrn=asrn)
    t = time.process_time()
    simulate(cfg, arms, agents, pulls, seed=1, asrn=asrn)
    out[name] = agents * pulls / (time.process_time() - t) / 1e6
print(json.dumps(out))
"""


def _run(src: Path) -> dict[str, float]:
    env_cmd = [sys.executable, "-c", _CHILD]
    proc = subprocess.run(env_cmd, env={"PYTHONPATH": str(src), "PATH": ""}, capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", type=Path, help="src folder of the other tree")
    parser.add_argument("new", type=Path, nargs="?", default=Path(__file__).resolve().parents[1] / "src")
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    results: dict[str, list[dict[str, float]]] = {"old": [], "new": []}
    for k in range(args.rounds):
        for label, src in (("old", args.old), ("new", args.new)):
            r = _run(src)
            results[label].append(r)
            print(f"round {k + 1} {label}: ASRN off {r['off']:.1f}, on {r['on']:.1f} M agent-steps per CPU-second")
    for label, rows in results.items():
        off = statistics.median(r["off"] for r in rows)
        on = statistics.median(r["on"] for r in rows)
        print(f"median {label}: ASRN off {off:.1f}, on {on:.1f} M agent-steps per CPU-second")


if __name__ == "__main__":
    main()
