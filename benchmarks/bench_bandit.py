"""Speed of the compiled bandit simulator against the plain per-step Python learner.

Prints agent-steps per second with ASRN off and on (fig 2's bandit and learner), the wall time
of fig 5's full grid (50 x 50 cells x 50 agents x 10000 pulls = 1.25e9 agent-steps, as
``asrn reproduce fig5`` runs it, without the plotting), and the ratio against
:class:`asrn.learners.tabular.TabularQAgent` measured in the same run on a small run. The load
average is printed too: on a shared machine, other work slows every number here.

    python benchmarks/bench_bandit.py            # full
    python benchmarks/bench_bandit.py --quick    # a smaller grid and runs
    python benchmarks/bench_bandit.py --arms 10  # the same lines for 10 arms (9 boring + 1), no fig 5
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numba

from asrn.experiments.bandit import config as bf
from asrn.experiments.bandit.figures import RUNS
from asrn.experiments.studies.config import boring_arms
from asrn.learners.fast import simulate
from asrn.learners.tabular import TabularQAgent
from asrn.scheme import ASRNConfig

LEARNER = bf.FIG2_LEARNER


def bandit(arms: int):
    """Fig 2's bandit for two arms; for more, the many-boring study's: ``arms - 1`` boring arms
    (mu 0, sigma ``linspace(0, 0.5, arms - 1)``) and the interesting one (mu 1, sigma 10)."""
    return bf.FIG2_ARMS if arms == 2 else boring_arms(arms - 1)


def fast_rate(arms, agents: int, pulls: int, asrn: ASRNConfig | None, repeats: int = 3) -> tuple[float, float]:
    """Best of ``repeats`` runs (summary mode, as fig 2 and 3 run): agent-steps per wall second,
    and per CPU second of this process times the thread count (the rate on an idle machine)."""
    start = time.perf_counter()
    simulate(LEARNER, arms, 8, 200, asrn=asrn, record="summary")  # compile, or load the cache
    print(f"  (first call, ASRN {'on' if asrn else 'off'}: {time.perf_counter() - start:.1f} s: compile or cache load)")
    best, best_cpu = float("inf"), float("inf")
    for r in range(repeats):
        start, cpu = time.perf_counter(), time.process_time()
        simulate(LEARNER, arms, agents, pulls, seed=r, asrn=asrn, record="summary")
        best = min(best, time.perf_counter() - start)
        best_cpu = min(best_cpu, time.process_time() - cpu)
    steps = agents * pulls
    return steps / best, steps / best_cpu * numba.get_num_threads()


def python_rate(arms, agents: int, pulls: int, asrn: ASRNConfig | None) -> float:
    """Agent-steps per second of the per-step Python learner, one pull per call."""
    start = time.perf_counter()
    for a in range(agents):
        agent = TabularQAgent(LEARNER, arms, seed=a, asrn=asrn)
        for _ in range(pulls):
            agent.pull()
    return agents * pulls / (time.perf_counter() - start)


def fig5_wall(grid: bf.GridFigure, with_asrn: bool) -> tuple[float, float]:
    """Wall seconds and CPU seconds / threads of one fig-5 grid."""
    preset = bf.BanditPreset(bf.REFERENCE.name, bf.REFERENCE.fig1, bf.REFERENCE.fig2, bf.REFERENCE.fig4, grid)
    with tempfile.TemporaryDirectory() as tmp:
        start, cpu = time.perf_counter(), time.process_time()
        run = RUNS["fig5-asrn" if with_asrn else "fig5"]
        run.simulate(preset, {"fig5-asrn" if with_asrn else "fig5": Path(tmp)}, run.seed(0))
        return time.perf_counter() - start, (time.process_time() - cpu) / numba.get_num_threads()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller runs (about 10 s)")
    parser.add_argument("--arms", type=int, default=2, help="arms K >= 2 (default 2: fig 2's bandit and fig 5)")
    args = parser.parse_args()
    if args.arms < 2:
        parser.error(f"--arms must be >= 2, got {args.arms}")
    arms = bandit(args.arms)
    agents, pulls = (400, 10000) if args.quick else (2000, 10000)
    grid = bf.GridFigure(n_left=10, n_right=10, left_step=1.0, right_step=2.0) if args.quick else bf.GridFigure()

    print(f"numba {numba.__version__}, {numba.get_num_threads()} thread(s), {os.cpu_count()} CPU(s)")
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    name = "fig 2 bandit" if args.arms == 2 else f"{args.arms}-armed bandit ({args.arms - 1} boring arms + 1)"
    print(f"{name}, {agents} agents x {pulls} pulls, summary records:")
    off, off_cpu = fast_rate(arms, agents, pulls, None)
    on, on_cpu = fast_rate(arms, agents, pulls, ASRNConfig(calibration=pulls // 10))
    threads = numba.get_num_threads()
    targets = (100, 60) if args.arms == 2 else ("-", 50)
    print(
        f"  compiled, ASRN off: {off / 1e6:8.1f} M agent-steps/s wall (target >= {targets[0]}); "
        f"{off_cpu / 1e6:.1f} M per CPU-second x {threads} threads"
    )
    print(
        f"  compiled, ASRN on:  {on / 1e6:8.1f} M agent-steps/s wall (target >= {targets[1]}); "
        f"{on_cpu / 1e6:.1f} M per CPU-second x {threads} threads"
    )
    print(
        f"  ASRN on / off: {on / off:.2f} wall, {on_cpu / off_cpu:.2f} per CPU-second (target >= 0.50, "
        "measured in this one run)"
    )

    py_agents, py_pulls = 4, 2500
    py_off = python_rate(arms, py_agents, py_pulls, None)
    py_on = python_rate(arms, py_agents, py_pulls, ASRNConfig(calibration=py_pulls // 10))
    print(f"per-step Python TabularQAgent, {py_agents} agents x {py_pulls} pulls:")
    print(f"  ASRN off: {py_off / 1e3:8.1f} k agent-steps/s   -> compiled is {off / py_off:,.0f}x faster")
    print(f"  ASRN on:  {py_on / 1e3:8.1f} k agent-steps/s   -> compiled is {on / py_on:,.0f}x faster")

    if args.arms != 2:
        print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        return
    steps = grid.agent_steps
    label = f"{grid.n_left} x {grid.n_right} cells x {grid.agents} agents x {grid.pulls} pulls = {steps:.3g}"
    print(f"fig 5 grid ({label} agent-steps):")
    for name, flag in (("ASRN off (fig5)", False), ("ASRN on (fig5-asrn)", True)):
        wall, cpu = fig5_wall(grid, with_asrn=flag)
        print(
            f"  {name}: {wall:6.1f} s wall ({steps / wall / 1e6:.0f} M agent-steps/s); "
            f"CPU time / threads {cpu:.1f} s (the wall time on an idle machine)"
        )
    print("  target for fig5: < 20 s wall for the full 1.25e9 grid")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
