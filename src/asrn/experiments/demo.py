"""The broken-armed bandit demo: the Boring Areas Trap without ASRN, and its cure with it.

Fig 2's parameters (:data:`asrn.envs.bandit.FIG2`, as the reference program ran it):
arms 0, 0 / 1, 10; alpha 0.1, gamma 0.9, epsilon 1 decayed by 0.999 per pull, optimal
initialisation, self bootstrap; ASRN calibrated on each agent's first tenth of the pulls. The
agents learn with the numpy reference learner :func:`asrn.learners.tabular.run_tabular`.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

from asrn import _validate
from asrn._io import UsageError
from asrn._validate import check_int, check_seed, format_bytes
from asrn.envs.bandit import FIG2
from asrn.envs.karmed import as_karms
from asrn.experiments.bandit.config import REFERENCE
from asrn.learners import tabular
from asrn.learners.tabular import run_tabular

SMOKE = {"agents": 20, "pulls": 300}
"""``asrn demo --smoke``: a run of a fraction of a second, the same code path."""


@dataclass(frozen=True)
class DemoResult:
    """The demo's outcome: the fraction of agents preferring the interesting arm at the end."""

    agents: int
    """Independent agents."""
    pulls: int
    """Pulls per agent."""
    fraction_right_without: float
    """Fraction preferring right after the last pull, without ASRN."""
    fraction_right_with: float
    """The same agents with ASRN."""
    seconds: float
    """Wall time of both runs."""


def memory_needed(agents: int, pulls: int) -> float:
    """Bytes the demo's larger run (the one with ASRN) allocates, estimated before anything is."""
    fig = replace(REFERENCE.fig2, agents=agents, pulls=pulls)
    return tabular._memory_needed(agents, pulls, as_karms(fig.arms).k, (), fig.asrn)


def _largest(fits: Callable[[int], bool], top: int) -> int:
    """The largest n in [0, top] with ``fits(n)`` (``fits`` true up to some n, false beyond)."""
    lo, hi = 0, top
    while lo < hi:
        mid = (lo + hi + 1) // 2
        lo, hi = (mid, hi) if fits(mid) else (lo, mid - 1)
    return lo


def check_demo_memory(agents: int, pulls: int, fraction: float = 0.9) -> float:
    """The estimate of :func:`memory_needed`, or :class:`~asrn._io.UsageError` when it does not fit in
    ``fraction`` of the memory available, naming the largest ``--agents`` (or ``--pulls``) that does."""
    needed = memory_needed(agents, pulls)
    available = _validate.available_memory()
    if available is None or needed <= fraction * available:
        return needed
    budget = fraction * available
    most = _largest(lambda a: memory_needed(a, pulls) <= budget, agents)
    if most >= 1:
        hint = f"at most --agents {most} fits at --pulls {pulls}"
    else:
        longest = _largest(lambda t: t < 100 or memory_needed(1, t) <= budget, pulls)
        hint = f"not one agent of {pulls} pulls fits; at most --pulls {longest} for one agent"
    raise UsageError(
        f"a run of {agents} agents x {pulls} pulls needs about {format_bytes(needed)} of memory, "
        f"{format_bytes(available)} is available: {hint}"
    )


PROGRESS_WORK = 5 * 10**7
"""Agent-pulls per run from which the demo shows a progress bar (on stderr): about 10 s a run."""


def _bar(label: str, pulls: int) -> Callable[[int], None] | None:
    from tqdm import tqdm

    bar = tqdm(total=pulls, desc=f"demo, {label}", unit="pull", file=sys.stderr, mininterval=2.0, leave=False)

    def tick(done: int) -> None:
        bar.update(done - bar.n)
        if done == pulls:
            bar.close()

    return tick


def run_demo(
    agents: int = 1000, pulls: int = FIG2.pulls, seed: int = 0, progress=None, show_bar: bool | None = None
) -> DemoResult:
    """Fig 2's bandit with ``agents`` agents of ``pulls`` pulls, without and with ASRN, same seed.

    ``progress(label, fraction)``, when given, hears each run's outcome as soon as it is known.
    ``show_bar``: a progress bar per run on stderr (default: for runs of :data:`PROGRESS_WORK`
    agent-pulls and more). Runs that do not fit in memory are refused before anything is allocated."""
    fig = replace(REFERENCE.fig2, agents=check_int("agents", agents, minimum=1), pulls=check_int("pulls", pulls, 100))
    seed = check_seed(seed)
    check_demo_memory(fig.agents, fig.pulls)
    if show_bar is None:
        show_bar = fig.agents * fig.pulls >= PROGRESS_WORK
    start = time.perf_counter()
    hook = _bar("without ASRN", fig.pulls) if show_bar else None
    plain = run_tabular(fig.learner, fig.arms, fig.agents, fig.pulls, seed=seed, record=(), on_pull=hook)
    if progress is not None:
        progress("without ASRN", float(plain.final_prefers_right.mean()))
    hook = _bar("with ASRN", fig.pulls) if show_bar else None
    noised = run_tabular(
        fig.learner, fig.arms, fig.agents, fig.pulls, seed=seed, asrn=fig.asrn, record=(), on_pull=hook
    )
    if progress is not None:
        progress("with ASRN", float(noised.final_prefers_right.mean()))
    return DemoResult(
        agents=fig.agents,
        pulls=fig.pulls,
        fraction_right_without=float(plain.final_prefers_right.mean()),
        fraction_right_with=float(noised.final_prefers_right.mean()),
        seconds=time.perf_counter() - start,
    )


SMOKE_NOTE = (
    "smoke run: it checks the install, and its fractions mean nothing (the trap needs thousands of pulls "
    "to close, and 20 agents leave intervals about 0.3 wide); `asrn demo` makes the comparison"
)
"""The line ``asrn demo --smoke`` adds to its output."""


def register(subparsers) -> None:
    """Add ``asrn demo`` to the command line."""
    p = subparsers.add_parser(
        "demo",
        help="broken-armed bandit with and without ASRN (about 5 s)",
        description=(
            "The paper's broken-armed bandit (fig 2's parameters): 1000 trained agents, the same seed, "
            "without and with ASRN, on the numpy reference learner. Without ASRN every agent ends in the "
            "Boring Areas Trap; with it about 80% stay on the interesting arm. About 5 s on a 2-core "
            "machine (it prints its own time)."
        ),
        epilog=(
            "examples:\n"
            "  asrn demo\n"
            "  asrn demo --agents 200 --seed 1\n"
            "  asrn demo --smoke                  # checks the install; its numbers mean nothing"
        ),
    )
    p.add_argument(
        "--agents",
        type=int,
        default=None,
        metavar="N",
        help=f"independent agents (default 1000; --smoke: {SMOKE['agents']})",
    )
    p.add_argument(
        "--pulls",
        type=int,
        default=None,
        metavar="T",
        help=f"pulls per agent, >= 100 (default {FIG2.pulls}; --smoke: {SMOKE['pulls']})",
    )
    p.add_argument("--seed", type=int, default=0, metavar="S", help="root seed, an integer in [0, 2**63) (default 0)")
    p.add_argument(
        "--smoke",
        action="store_true",
        help="a fraction of a second (20 agents x 300 pulls) that checks the install: too short for the "
        "trap to close, so its fractions mean nothing",
    )
    p.set_defaults(func=_main)


def _main(args) -> int:
    sizes = dict(SMOKE) if args.smoke else {"agents": 1000, "pulls": FIG2.pulls}
    sizes.update({k: v for k, v in (("agents", args.agents), ("pulls", args.pulls)) if v is not None})
    # Each line as soon as it is known: the header at once (bad input refused before), each run's
    # outcome when it ends.
    check_int("agents", sizes["agents"], minimum=1), check_int("pulls", sizes["pulls"], 100), check_seed(args.seed)
    needed = check_demo_memory(sizes["agents"], sizes["pulls"])
    memory = f", about {format_bytes(needed)} of memory" if needed >= 2**30 else ""
    print(
        f"broken-armed bandit, {sizes['agents']} agents x {sizes['pulls']} pulls (fig 2 parameters{memory})",
        flush=True,
    )

    def show(label: str, fraction: float) -> None:
        print(f"  fraction preferring right, {label + ':':13s} {fraction:.3f}", flush=True)

    res = run_demo(sizes["agents"], sizes["pulls"], args.seed, progress=show)
    if args.smoke:
        print(f"  {SMOKE_NOTE}")
    print(f"  ({res.seconds:.1f} s)")
    return 0
