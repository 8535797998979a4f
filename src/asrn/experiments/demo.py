"""The broken-armed bandit demo: the Boring Areas Trap without ASRN, and its cure with it.

Fig 2's parameters (SPEC section 3, reference program): arms 0, 0 / 1, 10; alpha 0.1, gamma 0.9,
epsilon 1 decayed by 0.999 per pull, optimal initialisation, self bootstrap; ASRN calibrated on
each agent's first tenth of the pulls.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from asrn._validate import check_int
from asrn.envs.bandit import BanditArms
from asrn.learners.tabular import TabularConfig, run_tabular
from asrn.scheme import ASRNConfig


@dataclass(frozen=True)
class DemoResult:
    agents: int
    pulls: int
    fraction_right_without: float
    fraction_right_with: float
    seconds: float


def run_demo(agents: int = 1000, pulls: int = 10000, seed: int = 0) -> DemoResult:
    agents = check_int("agents", agents, minimum=1)
    pulls = check_int("pulls", pulls, minimum=10)
    arms = BanditArms(mu_left=0.0, sigma_left=0.0, mu_right=1.0, sigma_right=10.0)
    config = TabularConfig(alpha=0.1, gamma=0.9, epsilon=1.0, epsilon_decay=0.999)
    start = time.perf_counter()
    plain = run_tabular(config, arms, agents, pulls, seed=seed, record=())
    noised = run_tabular(config, arms, agents, pulls, seed=seed, asrn=ASRNConfig(calibration=pulls // 10), record=())
    return DemoResult(
        agents=agents,
        pulls=pulls,
        fraction_right_without=float(plain.final_prefers_right.mean()),
        fraction_right_with=float(noised.final_prefers_right.mean()),
        seconds=time.perf_counter() - start,
    )


def register(subparsers) -> None:
    p = subparsers.add_parser("demo", help="broken-armed bandit with and without ASRN (a few seconds)")
    p.add_argument("--agents", type=int, default=1000, help="independent agents (default 1000)")
    p.add_argument("--pulls", type=int, default=10000, help="pulls per agent (default 10000)")
    p.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    p.set_defaults(func=_main)


def _main(args) -> int:
    res = run_demo(args.agents, args.pulls, args.seed)
    print(f"broken-armed bandit, {res.agents} agents x {res.pulls} pulls (fig 2 parameters)")
    print(f"  fraction preferring right, without ASRN: {res.fraction_right_without:.3f}")
    print(f"  fraction preferring right, with ASRN:    {res.fraction_right_with:.3f}")
    print(f"  ({res.seconds:.1f} s)")
    return 0
