"""A compiled simulator of many independent tabular agents on k-armed bandits, with ASRN.

The semantics are exactly those of :func:`asrn.learners.tabular.run_tabular`: per pull,
``epsilon <- epsilon * d``; explore with probability ``epsilon`` (an arm uniformly among the k),
else greedy (the highest Q, ties to the lowest index: with two arms, right iff
``Q_right > Q_left``); the arm pays ``Normal(mu_a, sigma_a^2)``; ``v = |alpha * delta|`` from the
raw reward (paper eq. 1); with ASRN on, each agent records its own ``(v, r)`` pairs during
calibration, fits (paper eqs. 2-3, the same fit as :func:`asrn.scheme.fit`) at the reward that
follows them, which passes unchanged, and then learns from ``r' ~ Normal(r, N_b^2)`` (paper eq. 4),
with the refit strategies of :class:`asrn.scheme.ASRNConfig` (``frozen``, ``window``, ``periodic``;
with ``periodic``, the reboot actions of rebooted ASRN, epsilon reset and alpha scaled at each
reboot, and the decay floor ``epsilon_min``: :mod:`asrn.learners.reboot`); the update is
``Q(a) <- Q(a) + alpha (r' + gamma B - Q(a))`` with ``B = Q(a)`` (``bootstrap="self"``) or ``max Q``
(``"max"``, paper eq. 5). The arms may switch at given pulls and their means drift
(:class:`asrn.envs.karmed.KArms`). Recorded per pull: the greedy choice *before* the update, the
loss ``|Q_new - Q_old|`` of the update made, and, when asked, whether the greedy choice is the
currently best arm and the regret of the arm pulled.

Why numba: the work is a long sequential recurrence per agent (each pull depends on the last),
independent across agents. Vectorising over agents with numpy pays a full pass over memory per
operation per pull; a compiled loop keeps one agent's state in registers and L1 for all its pulls
and runs agents in parallel with ``prange``. numba compiles plain Python/numpy code, so the kernel
reads like the reference learner, needs no C toolchain at install time, and is a maintained,
pip-installable dependency; compiled kernels are cached on disk, so only the first run pays the
compile time.

Per agent it also counts the pulls at which the greedy choice was arm 1 and sums the raw rewards
(:attr:`FastRun.good_share`, :attr:`FastRun.agent_gain`: the follow-up's metrics).

Compilation: one entry kernel per kind of run (two arms or k, ASRN on or off, full records or not),
so that a command compiles only what it uses; before a compile that numba's cache cannot spare,
:func:`simulate` says "compiling the simulator once (~N s)" on stderr, and :func:`warm_up` lets a
command compile before its progress bar starts.

Layout: :mod:`._rng` (per-agent xoshiro256++ streams, ziggurat normals), :mod:`._kernel_fit` (the
ASRN fit inside the kernel), :mod:`._kernel` (the pull-and-update and the parallel loop over
agents); this module packs the settings and unpacks the results.

Determinism: agent ``g`` draws from its own stream made from the root seed and ``g``, so its
numbers never depend on the thread that runs it. Cross-agent sums are accumulated per fixed block
of agents, in agent order, and the blocks are combined in block order: the partition depends on
the number of agents only. The streams differ from numpy's, so the simulator agrees with
:func:`run_tabular` in distribution (tested), and exactly wherever no randomness enters.

Memory: in ``"summary"`` mode it is ``O(blocks x pulls / stride + agents)`` (per-pull aggregates and
the final Q of each agent), never ``agents x pulls``; full per-agent traces only in ``"trace"`` mode.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np

from asrn._validate import check_choice, check_finite_outcome, check_int, check_memory
from asrn.envs.bandit import BanditArms
from asrn.envs.karmed import KArms, as_karms
from asrn.learners.fast import _kernel as kn
from asrn.learners.fast._kernel_fit import fast_fit
from asrn.learners.fast._rng import fast_normals, root_key
from asrn.learners.tabular import TabularConfig, optimal_q
from asrn.scheme import ASRNConfig

__all__ = [
    "RECORD_MODES",
    "FastRun",
    "announce_compile",
    "fast_fit",
    "fast_normals",
    "root_key",
    "set_threads",
    "simulate",
    "warm_up",
]

RECORD_MODES = ("final", "summary", "trace")
"""``final``: the last Q of every agent only; ``summary``: plus per-pull aggregates over agents;
``trace``: plus per-agent, per-pull reward, greedy choice, loss and Q."""

_INITS = {"optimal": kn.INIT_TABLE, "zeros": kn.INIT_ZEROS, "random": kn.INIT_RANDOM}
_REFITS = {"frozen": kn.FROZEN, "window": kn.WINDOW, "periodic": kn.PERIODIC}
_SUMMARY_BLOCK = 64
"""Agents per block of partial sums in summary mode; at most ``_MAX_BLOCKS`` blocks."""
_MAX_BLOCKS = 256
_FINAL_BLOCKS = 1024
"""Work units of the parallel loop when nothing is summed across agents (load balance only)."""
_CHUNK = 4
"""Blocks a thread takes at a time from the parallel loop."""


@dataclass(frozen=True)
class FastRun:
    """Results of :func:`simulate`. Agents are numbered cell by cell (``agent = cell * n + i``).

    Per-pull aggregates (``summary`` and ``trace`` modes) are over all agents of all cells; with
    several cells, run the summaries one cell at a time. With ``stride > 1`` each aggregate is
    summed over the ``stride`` pulls of its bin (the last bin may be shorter: :attr:`bin_pulls`).
    """

    q_final: np.ndarray
    """``(agents, k)``: Q after the last pull."""
    n_right: np.ndarray | None
    """``(pulls,)`` int: agents whose greedy choice before the pull was arm 1 (right)."""
    loss_sum_right: np.ndarray | None
    """``(pulls,)``: summed loss of the agents preferring arm 1 before the pull."""
    loss_sum_left: np.ndarray | None
    """``(pulls,)``: the same among the other agents."""
    reward: np.ndarray | None = None
    """Trace mode: ``(pulls, agents)`` raw reward (before any noise)."""
    prefers_right: np.ndarray | None = None
    """Trace mode: ``(pulls, agents)`` greedy choice before the update is arm 1."""
    loss: np.ndarray | None = None
    """Trace mode: ``(pulls, agents)`` ``|Q_new - Q_old|``."""
    q: np.ndarray | None = None
    """Trace mode: ``(pulls, agents, k)`` Q after each pull."""
    window_stats: np.ndarray | None = None
    """With ``windows``: ``(agents, windows, 4)``, per agent and pull window: summed loss while
    preferring right, pulls preferring right, summed loss while preferring left, pulls preferring
    left (for intervals by resampling agents)."""
    greedy: np.ndarray | None = None
    """Trace mode: ``(pulls, agents)`` the greedy arm before the update."""
    n_best: np.ndarray | None = None
    """With ``track_best``: ``(bins,)`` int, agents whose greedy choice is the currently best arm."""
    regret_sum: np.ndarray | None = None
    """With ``track_best``: ``(bins,)`` summed regret ``mu_best - mu_arm`` of the arms pulled."""
    best_final: np.ndarray | None = None
    """``(agents,)``: each agent's best arm after the last pull (drift makes it differ)."""
    agent_right: np.ndarray | None = None
    """``(agents,)`` int: pulls at which the agent's greedy choice before the pull was arm 1 (right)."""
    agent_gain: np.ndarray | None = None
    """``(agents,)``: the agent's total raw reward over the game (the follow-up's "gain")."""
    stride: int = 1
    n_pulls: int = 0

    @property
    def n_agents(self) -> int:
        return int(self.q_final.shape[0])

    @property
    def good_share(self) -> np.ndarray:
        """Per agent: the share of pulls at which its greedy choice before the pull was arm 1 (right),
        in [0, 1] (the follow-up paper's "good choices")."""
        if self.agent_right is None:
            raise ValueError("no per-agent counts in this result")
        return self.agent_right / self.n_pulls

    @property
    def final_prefers_right(self) -> np.ndarray:
        """Greedy preference for arm 1 (right) over arm 0 after the last pull, per agent."""
        return self.q_final[:, 1] > self.q_final[:, 0]

    @property
    def final_greedy(self) -> np.ndarray:
        """Greedy arm after the last pull, per agent (ties to the lowest index)."""
        return np.argmax(self.q_final, axis=1)

    @property
    def final_on_best(self) -> np.ndarray:
        """Per agent: is its greedy arm after the last pull its best arm then?"""
        return self.final_greedy == self.best_final

    @property
    def bin_pulls(self) -> np.ndarray:
        """Pulls summed in each bin of the per-pull aggregates."""
        starts = np.arange(0, self.n_pulls, self.stride)
        return np.minimum(starts + self.stride, self.n_pulls) - starts

    @property
    def fraction_right(self) -> np.ndarray:
        """Per pull (bin): fraction of agents whose greedy choice is right."""
        if self.n_right is None:
            raise ValueError("per-pull aggregates need record='summary' or 'trace'")
        return self.n_right / (self.n_agents * self.bin_pulls)

    @property
    def fraction_best(self) -> np.ndarray:
        """Per pull (bin): fraction of agents whose greedy choice is the currently best arm."""
        if self.n_best is None:
            raise ValueError("the fraction on the best arm needs track_best=True")
        return self.n_best / (self.n_agents * self.bin_pulls)

    @property
    def mean_regret(self) -> np.ndarray:
        """Per pull (bin): mean regret of the arm pulled, over agents."""
        if self.regret_sum is None:
            raise ValueError("regret needs track_best=True")
        return self.regret_sum / (self.n_agents * self.bin_pulls)

    def mean_loss(self) -> tuple[np.ndarray, np.ndarray]:
        """Per pull: mean loss among agents preferring right, and among those preferring left.

        NaN where a group is empty.
        """
        if self.n_right is None or self.loss_sum_right is None or self.loss_sum_left is None:
            raise ValueError("per-pull aggregates need record='summary' or 'trace'")
        n_r = self.n_right.astype(np.float64)
        n_l = self.n_agents * self.bin_pulls - n_r
        with np.errstate(invalid="ignore", divide="ignore"):
            right = np.where(n_r > 0, self.loss_sum_right / n_r, np.nan)
            left = np.where(n_l > 0, self.loss_sum_left / n_l, np.nan)
        return right, left


def _cells(arms: BanditArms | KArms | Sequence[BanditArms | KArms]) -> list[KArms]:
    single = isinstance(arms, (BanditArms, KArms))
    cells = [arms] if single else list(arms)
    if not cells or not all(isinstance(c, (BanditArms, KArms)) for c in cells):
        raise ValueError("arms must be a BanditArms or KArms, or a non-empty sequence of them")
    karms = [as_karms(c) for c in cells]
    first = karms[0]
    for c in karms[1:]:
        if c.k != first.k or [s.pull for s in c.switches] != [s.pull for s in first.switches] or c.drift != first.drift:
            raise ValueError("every cell must have the same number of arms, switch pulls and drift")
    return karms


def _pack_arms(cells: list[KArms], config: TabularConfig, n_agents: int, agent_offset: int):
    """The kernel's :class:`Arms` and the learner's starting Q table, one row per cell."""
    pieces = [c.pieces() for c in cells]
    mu = np.stack([p[1] for p in pieces])
    sigma = np.stack([p[2] for p in pieces])
    q_init = np.stack([optimal_q(config, c) for c in cells])
    # The kernel finds an agent's cell as global_index // n_agents: shift the tables so that the
    # first simulated agent maps to its row.
    first_cell = agent_offset // n_agents
    if first_cell:
        mu, sigma, q_init = (np.concatenate([np.zeros((first_cell, *x.shape[1:])), x]) for x in (mu, sigma, q_init))
    arms = kn.Arms(mu, sigma, pieces[0][0], cells[0].drift, n_agents)
    return arms, q_init


def _pack_learner(config: TabularConfig, q_init: np.ndarray) -> kn.Learner:
    return kn.Learner(
        config.alpha,
        config.gamma,
        config.epsilon,
        config.epsilon_decay,
        _INITS[config.init],
        config.init_scale,
        q_init,
        config.epsilon_min,
        bool(config.reboot_epsilon),
        config.reboot_alpha,
    )


def _pack_scheme(asrn: ASRNConfig | None) -> kn.Scheme:
    if asrn is None:
        return kn.Scheme(False, 1, 1, 0, False, kn.FROZEN, 1, 1, 1, -1.0)
    refit = _REFITS[asrn.refit]
    capacity = asrn.window_size if asrn.refit == "window" else asrn.calibration
    period = getattr(asrn, "period", None) or 1
    uniform_sigma = -1.0 if asrn.uniform_sigma is None else float(asrn.uniform_sigma)
    binning = asrn.binning == "uniform"
    return kn.Scheme(
        True, asrn.calibration, asrn.n_bins, asrn.wait, binning, refit, capacity, asrn.interval, period, uniform_sigma
    )


def _memory_needed(total: int, k: int, n_pulls: int, mode: int, stride: int, track_best: bool) -> float:
    """Bytes :func:`_records` will allocate, estimated before anything is (a user sets the sizes)."""
    pulls = -(-n_pulls // stride)
    blocks = min(-(-total // _SUMMARY_BLOCK), _MAX_BLOCKS) if mode >= 1 else 0
    aggregates = blocks * pulls * 8 * (3 + 2 * track_best)
    trace = total * n_pulls * (20 + 8 * k) if mode == 2 else 0
    return float(total) * 8 * (k + 1) + aggregates + float(trace)


def _windows(windows: Sequence[tuple[int, int]]) -> np.ndarray:
    """The pull windows as a ``(W, 2)`` array, each ``start <= stop``; anything else refused."""
    shape = "a pull range (start, stop) with start <= stop"
    if isinstance(windows, (str, bytes)) or not isinstance(windows, (Sequence, np.ndarray)):
        raise ValueError(f"windows must be a sequence of (start, stop) pull ranges, got {type(windows).__name__}")
    rows = []
    for i, w in enumerate(windows):
        if isinstance(w, (str, bytes)) or not isinstance(w, (Sequence, np.ndarray)) or len(w) != 2:
            raise ValueError(f"windows[{i}] must be {shape}, got {w!r}")
        lo, hi = check_int(f"windows[{i}] start", w[0]), check_int(f"windows[{i}] stop", w[1])
        if lo > hi:
            raise ValueError(f"windows[{i}] must be {shape}, got ({lo}, {hi})")
        rows.append((lo, hi))
    return np.array(rows, dtype=np.int64).reshape(-1, 2)


def _records(mode: int, total: int, k: int, n_pulls: int, stride: int, track_best: bool, windows) -> kn.Records:
    """Output arrays, empty where the mode does not fill them."""
    if mode == 0:
        block = max(1, -(-total // _FINAL_BLOCKS))
    else:
        block = max(_SUMMARY_BLOCK, -(-total // _MAX_BLOCKS))
    n_blocks = -(-total // block)
    agg = (n_blocks, -(-n_pulls // stride)) if mode >= 1 else (0, 0)
    best = agg if track_best else (0, 0)
    trace = (total, n_pulls) if mode == 2 else (0, 0)
    win = _windows(windows)
    if win.size and mode == 0:
        raise ValueError("windows need record='summary' or 'trace'")
    return kn.Records(
        mode,
        block,
        stride,
        track_best,
        np.empty((total, k)),
        np.empty(total, dtype=np.int64),
        np.zeros(agg, dtype=np.int64),
        np.zeros(agg),
        np.zeros(agg),
        np.zeros(best, dtype=np.int64),
        np.zeros(best),
        np.empty(trace),
        np.empty(trace, dtype=np.int32),
        np.empty(trace),
        np.empty((*trace, k)),
        win,
        np.zeros((total if win.size else 0, win.shape[0], 4)),
        np.zeros(total, dtype=np.int64),
        np.zeros(total),
    )


def _results(rec: kn.Records, n_pulls: int) -> FastRun:
    """Block partial sums combined in block order (the same numbers for any thread count)."""
    common = dict(best_final=rec.best_final, agent_right=rec.agent_right, agent_gain=rec.agent_gain)
    common.update(stride=rec.stride, n_pulls=n_pulls)
    if rec.mode == 0:
        return FastRun(rec.q_final, None, None, None, **common)
    sums = [np.zeros(rec.loss_right.shape[1]) for _ in range(3)]
    for b in range(rec.loss_right.shape[0]):
        sums[0] += rec.loss_right[b]
        sums[1] += rec.loss_left[b]
        if rec.track_best:
            sums[2] += rec.regret[b]
    if rec.track_best:
        common.update(n_best=rec.n_best.sum(axis=0), regret_sum=sums[2])
    if rec.win_stats.size or rec.windows.size:
        common["window_stats"] = rec.win_stats
    if rec.mode == 2:
        greedy = rec.tr_greedy.T.copy()
        common.update(
            reward=rec.tr_reward.T.copy(),
            greedy=greedy,
            prefers_right=greedy == 1,
            loss=rec.tr_loss.T.copy(),
            q=rec.tr_q.transpose(1, 0, 2).copy(),
        )
    return FastRun(rec.q_final, rec.n_right.sum(axis=0), sums[0], sums[1], **common)


def simulate(
    config: TabularConfig,
    arms: BanditArms | KArms | Sequence[BanditArms | KArms],
    n_agents: int,
    n_pulls: int,
    seed: int | np.random.SeedSequence = 0,
    asrn: ASRNConfig | None = None,
    record: str = "summary",
    agent_offset: int = 0,
    windows: Sequence[tuple[int, int]] = (),
    stride: int = 1,
    track_best: bool = False,
) -> FastRun:
    """Run ``n_agents`` independent tabular agents (per cell of ``arms``) for ``n_pulls`` pulls.

    Args:
        config: the learner (the semantics of :func:`asrn.learners.tabular.run_tabular`).
        arms: one bandit (two-armed :class:`BanditArms` or k-armed, possibly changing,
            :class:`KArms`), or a sequence of bandits (cells) with the same number of arms, switch
            pulls and drift, each played by ``n_agents`` agents.
        n_agents: agents per cell.
        n_pulls: pulls per agent.
        seed: root seed; agent ``g`` (global index) draws from its own stream made from
            ``(seed, g)``, so results depend on the seed only, never on the thread count.
        asrn: per-agent ASRN (any refit strategy), or ``None`` for plain Q-learning.
        record: ``"final"``, ``"summary"`` or ``"trace"`` (see :data:`RECORD_MODES`).
        agent_offset: global index of the first agent, so that a grid run in chunks gives the
            same numbers as in one piece (pass the first cell's index times ``n_agents`` and
            the chunk's cells as ``arms``).
        windows: pull ranges ``[start, stop)`` over which per-agent loss sums by preference are
            kept (``summary``/``trace`` modes; see :attr:`FastRun.window_stats`).
        stride: pulls per bin of the per-pull aggregates (summary mode), for long runs.
        track_best: also count the agents on the currently best arm and sum the regret, per pull.
    """
    n_agents = check_int("n_agents", n_agents, minimum=1)
    n_pulls = check_int("n_pulls", n_pulls, minimum=1)
    agent_offset = check_int("agent_offset", agent_offset, minimum=0)
    stride = check_int("stride", stride, minimum=1)
    check_choice("record", record, RECORD_MODES)
    if agent_offset % n_agents:
        raise ValueError(f"agent_offset must be a multiple of n_agents ({n_agents}), got {agent_offset}")
    if stride > 1 and record != "summary":
        raise ValueError("stride > 1 needs record='summary'")
    cells = _cells(arms)
    mode = RECORD_MODES.index(record)
    total = len(cells) * n_agents
    check_memory(
        _memory_needed(total, cells[0].k, n_pulls, mode, stride, bool(track_best)),
        f"a run of {total} agents ({len(cells)} cell(s) x {n_agents}) x {n_pulls} pulls (record={record!r})",
    )
    packed_arms, q_init = _pack_arms(cells, config, n_agents, agent_offset)
    rec = _records(mode, len(cells) * n_agents, cells[0].k, n_pulls, stride, bool(track_best), windows)
    root0, root1 = root_key(seed)
    streams = kn.Streams(root0, root1, agent_offset)
    # Blocks are handed to threads a few at a time, not in one static share each: on a busy
    # machine a thread that is descheduled then holds up only a few blocks. The partition into
    # blocks, and so every number, stays the same.
    full = bool(rec.windows.shape[0]) or mode == 2 or packed_arms.drift > 0.0 or bool(track_best)
    kernel = kn.kernel_for(full, cells[0].k == 2, asrn is not None, config.bootstrap == "max")
    announce_compile(kernel)
    with numba.parallel_chunksize(_CHUNK):
        kernel(n_pulls, _pack_learner(config, q_init), packed_arms, _pack_scheme(asrn), streams, rec)
    check_finite_outcome("simulate", rec.q_final, rec.loss_right, rec.loss_left, asrn=asrn is not None)
    return _results(rec, n_pulls)


def set_threads(n: int) -> None:
    """Set numba's thread count (results do not depend on it)."""
    numba.set_num_threads(check_int("threads", n, minimum=1))


COMPILE_SECONDS = {"first": 45, "more": 13}
"""About how long numba takes to compile an entry kernel: the first of a process (it compiles the
parts every kernel shares: the fit, the generator, the parallel loop) and each further one. Wall
times measured with an empty cache on the idle 2-core machine (``benchmarks/bench_bandit.py``'s
first calls over six runs: 38.2-50.9 s, then 10.6-15.1 s); a loaded machine takes longer (77 s, then 18 s and
16 s of CPU, see ``docs/results/studies/rebooted/README.md``)."""


def _cached(kernel) -> bool:
    """Whether ``kernel`` is compiled in this process, or numba's disk cache holds a build of its
    current source (the index file newer than the source: what numba itself checks)."""
    if kernel.overloads:
        return True
    try:
        index = kernel._cache._cache_file._index_path
        source = kernel.py_func.__code__.co_filename
        return os.path.getmtime(index) >= os.path.getmtime(source)
    except (AttributeError, OSError):
        return False


def announce_compile(kernel, stream=None) -> bool:
    """Say "compiling the simulator once (~N s)" (to stderr) before the first call of ``kernel``
    when numba has to compile it, not when it loads from the cache; return whether it did."""
    if _cached(kernel):
        return False
    first = not any(k.overloads for k in kn.KERNELS.values())
    seconds = COMPILE_SECONDS["first" if first else "more"]
    print(f"compiling the simulator once (~{seconds} s)", file=stream or sys.stderr, flush=True)
    return True


def warm_up(k: int = 2, asrn: bool = True, full: bool = False) -> None:
    """Compile (or load from the cache) the kernel of runs with ``k`` arms, ASRN on or off and full
    records or not, with a tiny run: so that a command can compile before its progress bar starts."""
    arms = KArms(mu=(0.0,) * (k - 1) + (1.0,), sigma=(0.0,) * (k - 1) + (10.0,))
    scheme = ASRNConfig(calibration=10) if asrn or full else None
    simulate(TabularConfig(), arms, 1, 20, asrn=scheme, record="trace" if full else "summary")
