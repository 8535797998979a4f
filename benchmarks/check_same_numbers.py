"""Whether two source trees' compiled simulators give the same numbers, bit for bit.

    python benchmarks/check_same_numbers.py OLD_SRC [NEW_SRC]

``OLD_SRC`` is the ``src`` folder of another checkout (``git worktree add /tmp/old 0176bde``, then
``/tmp/old/src``); ``NEW_SRC`` defaults to this checkout's. Each tree runs, in a process of its own
with a numba cache of its own, 20 kinds of run (ASRN off, frozen, periodic with reboots, window,
wait, a uniform sigma, 40 bins; 2, 5 and 10 arms; both bootstraps; several cells; summary and final
records; strides; odd block counts; one agent), each with seeds 0 and 5, and hashes every array
of the result. Prints one line per run that differs and a last line with the count; exits 1 when
any differs. Compiling takes a few minutes per tree.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

_CHILD = r"""
import hashlib, json
import numpy as np
import asrn
from asrn.envs.bandit import BanditArms
from asrn.experiments.studies.config import boring_arms
from asrn.learners.fast import simulate
from asrn.learners.tabular import TabularConfig
from asrn.scheme import ASRNConfig

two = BanditArms(mu_left=0.0, sigma_left=0.0, mu_right=1.0, sigma_right=10.0)
other = BanditArms(mu_left=0.5, sigma_left=1.0, mu_right=1.0, sigma_right=5.0)
base = dict(alpha=0.1, gamma=0.9, epsilon=1.0, epsilon_decay=0.999)
plain = TabularConfig(**base)
reboots = TabularConfig(**base, epsilon_min=0.01, reboot_epsilon=True, reboot_alpha=0.5)
best = TabularConfig(**base, bootstrap="max")
periodic = dict(calibration=200, refit="periodic", period=1000, n_bins=5)
RUNS = {
    "2 arms off": (plain, two, 1000, 3000, None, "summary", 1),
    "2 arms frozen": (plain, two, 1000, 3000, ASRNConfig(calibration=300), "summary", 1),
    "2 arms odd blocks, stride 7": (plain, two, 333, 2000, ASRNConfig(calibration=200), "summary", 7),
    "2 arms final records": (plain, two, 777, 2000, ASRNConfig(calibration=200), "final", 1),
    "3 cells": (plain, [two, other, two], 150, 2000, ASRNConfig(calibration=200), "summary", 3),
    "periodic, reboots": (reboots, two, 500, 5000, ASRNConfig(**periodic), "summary", 10),
    "window": (plain, two, 300, 4000, ASRNConfig(calibration=200, refit="window", window=300, refit_interval=100),
               "summary", 1),
    "wait": (plain, two, 200, 3000, ASRNConfig(calibration=200, wait=100), "summary", 1),
    "uniform sigma": (plain, two, 200, 3000, ASRNConfig(calibration=200, uniform_sigma=3.0), "summary", 1),
    "40 bins": (plain, two, 200, 3000, ASRNConfig(calibration=400, n_bins=40), "summary", 1),
    "10 arms off": (plain, boring_arms(9), 700, 3000, None, "summary", 1),
    "10 arms frozen": (plain, boring_arms(9), 700, 3000, ASRNConfig(calibration=300), "summary", 4),
    "5 arms periodic, reboots": (reboots, boring_arms(4), 300, 5000, ASRNConfig(**periodic), "summary", 10),
    "5 arms final records": (plain, boring_arms(4), 1500, 1000, ASRNConfig(calibration=100), "final", 1),
    "1 agent": (plain, two, 1, 500, ASRNConfig(calibration=50), "summary", 1),
    "2 arms off, final records": (plain, two, 3000, 1000, None, "final", 1),
    "max bootstrap, off": (best, other, 500, 3000, None, "summary", 1),
    "max bootstrap, frozen": (best, two, 500, 3000, ASRNConfig(calibration=300), "summary", 2),
    "max bootstrap, 10 arms": (best, boring_arms(9), 300, 3000, ASRNConfig(calibration=300), "summary", 1),
    "max bootstrap, 5 arms periodic": (best, boring_arms(4), 300, 4000, ASRNConfig(**periodic), "final", 1),
}
FIELDS = ("q_final", "n_right", "loss_sum_right", "loss_sum_left", "agent_right", "agent_gain")
out = {}
for name, (config, arms, agents, pulls, scheme, record, stride) in RUNS.items():
    for seed in (0, 5):
        run = simulate(config, arms, agents, pulls, seed=seed, asrn=scheme, record=record, stride=stride)
        digest = hashlib.sha256()
        for field in FIELDS:
            value = getattr(run, field)
            if value is not None:
                digest.update(field.encode() + np.ascontiguousarray(value).tobytes())
        out[f"{name}, seed {seed}"] = digest.hexdigest()
print(json.dumps({"from": asrn.__file__, "runs": out}))
"""


def _digests(src: Path) -> dict[str, str]:
    with tempfile.TemporaryDirectory() as cache:
        env = {"PYTHONPATH": str(src), "PATH": "", "NUMBA_CACHE_DIR": cache}
        proc = subprocess.run([sys.executable, "-c", _CHILD], env=env, capture_output=True, text=True, check=True)
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    if not Path(result["from"]).resolve().is_relative_to(src.resolve()):
        raise SystemExit(f"asrn was imported from {result['from']}, not from {src}")
    return result["runs"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", type=Path, help="src folder of the other tree")
    parser.add_argument("new", type=Path, nargs="?", default=Path(__file__).resolve().parents[1] / "src")
    args = parser.parse_args()
    old, new = _digests(args.old), _digests(args.new)
    differ = [name for name in old if old[name] != new.get(name)]
    for name in differ:
        print(f"differs: {name}")
    print(f"{len(old) - len(differ)} of {len(old)} runs give the same numbers in both trees")
    sys.exit(1 if differ else 0)


if __name__ == "__main__":
    main()
