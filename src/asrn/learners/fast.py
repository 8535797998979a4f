"""A compiled simulator of many independent tabular agents on two-armed bandits, with ASRN.

The semantics are exactly those of :func:`asrn.learners.tabular.run_tabular` (SPEC section 2):
per pull, ``epsilon <- epsilon * d``; explore with probability ``epsilon`` (an arm uniformly at
random), else greedy (right iff ``Q_right > Q_left``); the arm pays ``Normal(mu_a, sigma_a^2)``;
``v = |alpha * delta|`` from the raw reward (paper eq. 1); with ASRN on, each agent records its
own ``(v, r)`` pairs during calibration, fits once (paper eqs. 2-3, the same fit as
:func:`asrn.scheme.fit`) and then learns from ``r' ~ Normal(r, N_b^2)`` (paper eq. 4); the update is
``Q(a) <- Q(a) + alpha (r' + gamma B - Q(a))`` with ``B = Q(a)`` (``bootstrap="self"``) or
``max Q`` (``"max"``, paper eq. 5). Recorded per pull: the greedy preference *before* the update and
the loss ``|Q_new - Q_old|`` of the update made.

Why numba: the work is a long sequential recurrence per agent (each pull depends on the last),
independent across agents. Vectorising over agents with numpy pays a full pass over memory per
operation per pull; a compiled loop keeps one agent's whole state in registers for all its pulls
and runs agents in parallel with ``prange``. numba compiles plain Python/numpy code, so the kernel
reads like the reference learner, needs no C toolchain at install time, and is a maintained,
pip-installable dependency (wheels for every platform numpy supports); compiled kernels are cached
on disk, so only the first run pays the compile time.

Determinism: every agent owns a xoshiro256++ generator whose state is derived with splitmix64 from
the root seed and the agent's global index, so an agent's numbers never depend on which thread
runs it or on how many threads there are. Normal draws use a 256-layer ziggurat (Marsaglia and
Tsang, 2000). Cross-agent sums (the per-pull loss by preference group) are accumulated per fixed
block of agents, in agent order, and the blocks are combined in block order: the partition depends
on the number of agents only. The streams differ from numpy's, so the fast simulator agrees with
:func:`run_tabular` in distribution (tested), and exactly wherever no randomness enters.

Memory: in ``"summary"`` mode it is ``O(blocks x pulls + agents)`` (per-pull aggregates and the final
Q of each agent), never ``agents x pulls``; full per-agent traces only in ``"trace"`` mode.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
from numba import njit, prange

from asrn._validate import check_choice, check_int
from asrn.envs.bandit import BanditArms
from asrn.learners.tabular import TabularConfig
from asrn.scheme import ASRNConfig

RECORD_MODES = ("final", "summary", "trace")
"""``final``: the last Q of every agent only; ``summary``: plus per-pull aggregates over agents;
``trace``: plus per-agent, per-pull reward, preference, loss and Q."""

_INITS = {"optimal": 0, "zeros": 1, "random": 2}
_SUMMARY_BLOCK = 64
"""Agents per block of partial sums in summary mode; at most ``_MAX_BLOCKS`` blocks."""
_MAX_BLOCKS = 256
_FINAL_BLOCKS = 1024
_CHUNK = 4
"""Blocks a thread takes at a time from the parallel loop."""
"""Work units of the parallel loop when nothing is summed across agents (load balance only)."""

# --------------------------------------------------------------------------------------------
# Random numbers: splitmix64 seeding, xoshiro256++, ziggurat normals
# --------------------------------------------------------------------------------------------

_U64 = np.uint64
_GOLDEN = _U64(0x9E3779B97F4A7C15)
_MIX1 = _U64(0xBF58476D1CE4E5B9)
_MIX2 = _U64(0x94D049BB133111EB)
_TO_UNIT = 1.0 / 9007199254740992.0  # 2**-53


def _ziggurat_tables(layers: int = 256) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Layer widths ``x``, acceptance ratios ``x[i+1] / x[i]`` and ``f(x) = exp(-x^2/2)``.

    ``R`` and the common layer area ``V`` are Marsaglia and Tsang's values for 256 layers.
    """
    R = 3.6541528853610088
    V = 0.00492867323399
    x = np.empty(layers + 1)
    x[0] = V / math.exp(-0.5 * R * R)
    x[1] = R
    for i in range(2, layers):
        x[i] = math.sqrt(-2.0 * math.log(V / x[i - 1] + math.exp(-0.5 * x[i - 1] ** 2)))
    x[layers] = 0.0
    ratio = x[1:] / x[:-1]
    return x, ratio, np.exp(-0.5 * x * x), R


_ZIG_X, _ZIG_RATIO, _ZIG_F, _ZIG_R = _ziggurat_tables()


@njit(inline="always")
def _rotl(x, k):
    return (x << _U64(k)) | (x >> _U64(64 - k))


@njit(inline="always")
def _splitmix(state):
    """One splitmix64 step: returns (output, new state)."""
    state = state + _GOLDEN
    z = state
    z = (z ^ (z >> _U64(30))) * _MIX1
    z = (z ^ (z >> _U64(27))) * _MIX2
    return z ^ (z >> _U64(31)), state


@njit(inline="always")
def _seed_agent(root0, root1, agent):
    """xoshiro256++ state of one agent from the root key and the agent's global index."""
    h, _ = _splitmix(_U64(agent) ^ root1)
    state = h + root0
    s0, state = _splitmix(state)
    s1, state = _splitmix(state)
    s2, state = _splitmix(state)
    s3, state = _splitmix(state)
    return s0, s1, s2, s3


@njit(inline="always")
def _next(s0, s1, s2, s3):
    """xoshiro256++: returns (64 random bits, new state)."""
    out = _rotl(s0 + s3, 23) + s0
    t = s1 << _U64(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = _rotl(s3, 45)
    return out, s0, s1, s2, s3


@njit(inline="always")
def _uniform(s0, s1, s2, s3):
    """A double in [0, 1) from the top 53 bits."""
    bits, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
    return float(bits >> _U64(11)) * _TO_UNIT, s0, s1, s2, s3


@njit(inline="always")
def _uniform_open(s0, s1, s2, s3):
    """A double in (0, 1), safe for ``log``."""
    bits, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
    return (float(bits >> _U64(11)) + 0.5) * _TO_UNIT, s0, s1, s2, s3


@njit(inline="always")
def _normal(s0, s1, s2, s3, zx, zratio, zf, zr):
    """A standard normal draw by the ziggurat method: one 64-bit draw in ~99% of cases.

    The common case is inlined into the caller; the rare rest is :func:`_normal_slow`.
    """
    bits, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
    i = np.intp(bits & _U64(0xFF))
    u = 2.0 * (float(bits >> _U64(11)) * _TO_UNIT) - 1.0
    if abs(u) < zratio[i]:
        return u * zx[i], s0, s1, s2, s3
    return _normal_slow(i, u, s0, s1, s2, s3, zx, zratio, zf, zr)


@njit
def _normal_slow(i, u, s0, s1, s2, s3, zx, zratio, zf, zr):
    """The ziggurat outside a layer's inner rectangle: the tail, or a wedge test, else retry."""
    while True:
        if i == 0:
            # Base layer outside [-R, R]: Marsaglia's exact sampler of the normal tail.
            while True:
                a, s0, s1, s2, s3 = _uniform_open(s0, s1, s2, s3)
                b, s0, s1, s2, s3 = _uniform_open(s0, s1, s2, s3)
                xt = -math.log(a) / zr
                yt = -math.log(b)
                if yt + yt >= xt * xt:
                    break
            return (zr + xt) if u > 0.0 else -(zr + xt), s0, s1, s2, s3
        x = u * zx[i]
        y, s0, s1, s2, s3 = _uniform(s0, s1, s2, s3)
        if zf[i] + y * (zf[i + 1] - zf[i]) < math.exp(-0.5 * x * x):
            return x, s0, s1, s2, s3
        bits, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
        i = np.intp(bits & _U64(0xFF))
        u = 2.0 * (float(bits >> _U64(11)) * _TO_UNIT) - 1.0
        if abs(u) < zratio[i]:
            return u * zx[i], s0, s1, s2, s3


@njit(cache=True)
def _normals_kernel(root0, root1, n_streams, n_draws, zx, zratio, zf, zr):
    """Draws of the in-kernel normal sampler (for tests of its distribution)."""
    out = np.empty((n_streams, n_draws))
    for a in range(n_streams):
        s0, s1, s2, s3 = _seed_agent(root0, root1, a)
        for j in range(n_draws):
            z, s0, s1, s2, s3 = _normal(s0, s1, s2, s3, zx, zratio, zf, zr)
            out[a, j] = z
    return out


# --------------------------------------------------------------------------------------------
# The ASRN fit inside the kernel (same result as asrn.scheme.fit)
# --------------------------------------------------------------------------------------------


@njit
def _stable_argsort(v):
    """Indices that sort ``v`` (finite, >= 0) ascending, ties in arrival order.

    An LSD radix sort on the IEEE-754 bits, which are ordered like the values for non-negative
    doubles; radix sorting is stable by construction and, for the ~1000 samples of a calibration,
    several times faster than a comparison merge sort. Byte passes on which all keys agree are
    skipped.
    """
    n = v.shape[0]
    # Keys travel with their indices so that every pass reads them in order.
    keys = v.copy().view(np.uint64)
    keys_tmp = np.empty(n, dtype=np.uint64)
    idx = np.arange(n)
    tmp = np.empty(n, dtype=np.int64)
    count = np.empty(256, dtype=np.int64)
    for byte in range(8):
        shift = _U64(8 * byte)
        count[:] = 0
        for j in range(n):
            count[np.intp((keys[j] >> shift) & _U64(0xFF))] += 1
        if count.max() == n:
            continue
        pos = 0
        for c in range(256):
            k = count[c]
            count[c] = pos
            pos += k
        for j in range(n):
            key = keys[j]
            c = np.intp((key >> shift) & _U64(0xFF))
            keys_tmp[count[c]] = key
            tmp[count[c]] = idx[j]
            count[c] += 1
        idx, tmp = tmp, idx
        keys, keys_tmp = keys_tmp, keys
    return idx


@njit
def _fit_into(v, r, n_bins, uniform, edges, noise):
    """Fit ASRN on ``(v, r)`` (paper eqs. 2-3); write the edges and ``N_b`` into the given arrays.

    Quantile binning: a stable sort by ``v`` (ties keep arrival order), ``K // B`` samples per
    bin, remainder dropped, lower edge = smallest ``v`` of the bin. Uniform: equal-width bins over
    ``[min v, max v]``, samples placed by the apply rule. ``S_b`` with ddof 0; an empty bin has
    ``S_b = 0``. Returns ``S``.
    """
    K = v.shape[0]
    S = np.zeros(n_bins)
    if not uniform:
        order = _stable_argsort(v)
        step = K // n_bins
        for b in range(n_bins):
            edges[b] = v[order[b * step]]
            mean = 0.0
            for j in range(b * step, (b + 1) * step):
                mean += r[order[j]]
            mean /= step
            var = 0.0
            for j in range(b * step, (b + 1) * step):
                d = r[order[j]] - mean
                var += d * d
            S[b] = math.sqrt(var / step)
    else:
        lo = v.min()
        hi = v.max()
        for b in range(n_bins):
            edges[b] = lo + (hi - lo) * (b / n_bins)
        count = np.zeros(n_bins, dtype=np.int64)
        total = np.zeros(n_bins)
        member = np.empty(K, dtype=np.int64)
        for j in range(K):
            b = _bin_of(v[j], edges, n_bins)
            member[j] = b
            count[b] += 1
            total[b] += r[j]
        for b in range(n_bins):
            if count[b] > 0:
                total[b] /= count[b]
        var = np.zeros(n_bins)
        for j in range(K):
            d = r[j] - total[member[j]]
            var[member[j]] += d * d
        for b in range(n_bins):
            if count[b] > 0:
                S[b] = math.sqrt(var[b] / count[b])
    s_max = S.max()
    for b in range(n_bins):
        noise[b] = math.sqrt(max(s_max * s_max - S[b] * S[b], 0.0))
    return S


@njit(inline="always")
def _bin_of(v, edges, n_bins):
    """The largest ``b`` with ``edges[b] <= v``; 0 below every edge (the top bin is open).

    Edges ascend, so that ``b`` is the count of edges ``1..B-1`` at or below ``v``: counted without
    branches, since where ``v`` falls is unpredictable from one pull to the next.
    """
    b = 0
    for j in range(1, n_bins):
        b += edges[j] <= v
    return b


@njit(cache=True)
def _fit_kernel(v, r, n_bins, uniform):
    """Batch entry point of :func:`_fit_into` over rows (for tests against :func:`asrn.scheme.fit`)."""
    n = v.shape[0]
    edges = np.empty((n, n_bins))
    S = np.empty((n, n_bins))
    N = np.empty((n, n_bins))
    for i in range(n):
        S[i] = _fit_into(v[i], r[i], n_bins, uniform, edges[i], N[i])
    return edges, S, N


# --------------------------------------------------------------------------------------------
# The simulation kernel
# --------------------------------------------------------------------------------------------


@njit(inline="always")
def _pull(q0, q1, eps, mu0, mu1, sd0, sd1, gamma, boot_max, s0, s1, s2, s3, zx, zratio, zf, zr):
    """Act (epsilon-greedy, epsilon already decayed) and draw the reward.

    Returns the greedy preference before the update, the arm, its Q, the raw reward, the rest of
    the TD target ``gamma * B - Q(a)`` and the generator state.
    """
    greedy = q1 > q0
    # One uniform decides both: given u < eps, u / eps is uniform, so u < eps / 2 is the fair
    # coin of the random arm.
    u, s0, s1, s2, s3 = _uniform(s0, s1, s2, s3)
    if u < eps:
        arm = 1 if u < 0.5 * eps else 0
    else:
        arm = 1 if greedy else 0
    if arm == 1:
        q_a, r, sd = q1, mu1, sd1
    else:
        q_a, r, sd = q0, mu0, sd0
    if sd > 0.0:
        z, s0, s1, s2, s3 = _normal(s0, s1, s2, s3, zx, zratio, zf, zr)
        r = r + sd * z
    boot = max(q0, q1) if boot_max else q_a
    return greedy, arm, q_a, r, gamma * boot - q_a, s0, s1, s2, s3


@njit(inline="always")
def _record(
    blk,
    a,
    t,
    greedy,
    loss,
    r,
    q0,
    q1,
    mode,
    n_right,
    loss_right,
    loss_left,
    windows,
    win_stats,
    tr_reward,
    tr_right,
    tr_loss,
    tr_q,
):
    """Per-pull records: block partial sums, per-agent window sums, traces."""
    if greedy:
        n_right[blk, t] += 1
        loss_right[blk, t] += loss
    else:
        loss_left[blk, t] += loss
    for w in range(windows.shape[0]):
        if windows[w, 0] <= t < windows[w, 1]:
            if greedy:
                win_stats[a, w, 0] += loss
                win_stats[a, w, 1] += 1.0
            else:
                win_stats[a, w, 2] += loss
                win_stats[a, w, 3] += 1.0
    if mode == 2:
        tr_reward[a, t] = r
        tr_right[a, t] = greedy
        tr_loss[a, t] = loss
        tr_q[a, t, 0] = q0
        tr_q[a, t, 1] = q1


@njit(parallel=True, cache=True)
def _simulate_kernel(
    mu,  # (cells, 2) arm means
    sigma,  # (cells, 2) arm standard deviations
    agents_per_cell,
    agent_offset,  # global index of the first agent simulated (for chunked runs)
    n_pulls,
    alpha,
    gamma,
    eps0,
    decay,
    boot_max,
    init_mode,
    init_scale,
    asrn_on,
    calibration,
    n_bins,
    wait,
    uniform,
    root0,
    root1,
    block_size,
    mode,  # 0 final, 1 summary, 2 trace
    zx,
    zratio,
    zf,
    zr,
    q_final,  # (agents, 2) out
    n_right,  # (blocks, pulls) out, mode >= 1
    loss_right,  # (blocks, pulls) out, mode >= 1
    loss_left,  # (blocks, pulls) out, mode >= 1
    tr_reward,  # (agents, pulls) out, mode 2
    tr_right,  # (agents, pulls) out, mode 2
    tr_loss,  # (agents, pulls) out, mode 2
    tr_q,  # (agents, pulls, 2) out, mode 2
    windows,  # (W, 2) int64 [start, stop) pull ranges, mode >= 1
    win_stats,  # (agents, W, 4) out: loss sum right, n right, loss sum left, n left
):
    n_agents = q_final.shape[0]
    n_blocks = (n_agents + block_size - 1) // block_size
    apply_from = wait + calibration
    for blk in prange(n_blocks):
        vbuf = np.empty(calibration)
        rbuf = np.empty(calibration)
        edges = np.zeros(n_bins)
        noise = np.zeros(n_bins)
        for a in range(blk * block_size, min((blk + 1) * block_size, n_agents)):
            g = agent_offset + a
            cell = g // agents_per_cell
            mu0, mu1 = mu[cell, 0], mu[cell, 1]
            sd0, sd1 = sigma[cell, 0], sigma[cell, 1]
            s0, s1, s2, s3 = _seed_agent(root0, root1, g)
            if init_mode == 0:
                if boot_max:
                    top = gamma * max(mu0, mu1) / (1.0 - gamma)
                    q0, q1 = mu0 + top, mu1 + top
                else:
                    q0, q1 = mu0 / (1.0 - gamma), mu1 / (1.0 - gamma)
            elif init_mode == 1:
                q0, q1 = 0.0, 0.0
            else:
                z, s0, s1, s2, s3 = _normal(s0, s1, s2, s3, zx, zratio, zf, zr)
                q0 = init_scale * z
                z, s0, s1, s2, s3 = _normal(s0, s1, s2, s3, zx, zratio, zf, zr)
                q1 = init_scale * z
            eps = eps0
            # Three phases, each its own loop so that no pull tests which phase it is in: plain
            # pulls (all of them without ASRN), calibration pulls (record v and r), noised pulls.
            calib_from = min(wait, n_pulls) if asrn_on else n_pulls
            calib_to = min(apply_from, n_pulls) if asrn_on else n_pulls
            for t in range(calib_from):
                eps *= decay
                greedy, arm, q_a, r, rest, s0, s1, s2, s3 = _pull(
                    q0, q1, eps, mu0, mu1, sd0, sd1, gamma, boot_max, s0, s1, s2, s3, zx, zratio, zf, zr
                )
                step = alpha * (r + rest)
                q0, q1 = (q0, q_a + step) if arm == 1 else (q_a + step, q1)
                if mode >= 1:
                    _record(
                        blk,
                        a,
                        t,
                        greedy,
                        abs(step),
                        r,
                        q0,
                        q1,
                        mode,
                        n_right,
                        loss_right,
                        loss_left,
                        windows,
                        win_stats,
                        tr_reward,
                        tr_right,
                        tr_loss,
                        tr_q,
                    )
            for t in range(calib_from, calib_to):
                eps *= decay
                greedy, arm, q_a, r, rest, s0, s1, s2, s3 = _pull(
                    q0, q1, eps, mu0, mu1, sd0, sd1, gamma, boot_max, s0, s1, s2, s3, zx, zratio, zf, zr
                )
                step = alpha * (r + rest)
                vbuf[t - wait] = abs(step)
                rbuf[t - wait] = r
                q0, q1 = (q0, q_a + step) if arm == 1 else (q_a + step, q1)
                if mode >= 1:
                    _record(
                        blk,
                        a,
                        t,
                        greedy,
                        abs(step),
                        r,
                        q0,
                        q1,
                        mode,
                        n_right,
                        loss_right,
                        loss_left,
                        windows,
                        win_stats,
                        tr_reward,
                        tr_right,
                        tr_loss,
                        tr_q,
                    )
            if asrn_on and n_pulls >= apply_from:
                _fit_into(vbuf, rbuf, n_bins, uniform, edges, noise)
            for t in range(calib_to, n_pulls):
                eps *= decay
                greedy, arm, q_a, r, rest, s0, s1, s2, s3 = _pull(
                    q0, q1, eps, mu0, mu1, sd0, sd1, gamma, boot_max, s0, s1, s2, s3, zx, zratio, zf, zr
                )
                # v from the raw reward (paper eq. 1) picks the bin; the update uses r' (eq. 4).
                nb = noise[_bin_of(abs(alpha * (r + rest)), edges, n_bins)]
                r_used = r
                if nb > 0.0:
                    z, s0, s1, s2, s3 = _normal(s0, s1, s2, s3, zx, zratio, zf, zr)
                    r_used = r + nb * z
                step = alpha * (r_used + rest)
                q0, q1 = (q0, q_a + step) if arm == 1 else (q_a + step, q1)
                if mode >= 1:
                    _record(
                        blk,
                        a,
                        t,
                        greedy,
                        abs(step),
                        r,
                        q0,
                        q1,
                        mode,
                        n_right,
                        loss_right,
                        loss_left,
                        windows,
                        win_stats,
                        tr_reward,
                        tr_right,
                        tr_loss,
                        tr_q,
                    )
            q_final[a, 0] = q0
            q_final[a, 1] = q1


# --------------------------------------------------------------------------------------------
# Python API
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FastRun:
    """Results of :func:`simulate`. Agents are numbered cell by cell (``agent = cell * n + i``).

    Per-pull aggregates (``summary`` and ``trace`` modes) are over all agents of all cells; with
    several cells, run the summaries one cell at a time.
    """

    q_final: np.ndarray
    """``(agents, 2)``: Q after the last pull."""
    n_right: np.ndarray | None
    """``(pulls,)`` int: agents whose greedy choice before the pull was right."""
    loss_sum_right: np.ndarray | None
    """``(pulls,)``: summed loss of the agents preferring right before the pull."""
    loss_sum_left: np.ndarray | None
    """``(pulls,)``: the same among agents preferring left."""
    reward: np.ndarray | None = None
    """Trace mode: ``(pulls, agents)`` raw reward (before any noise)."""
    prefers_right: np.ndarray | None = None
    """Trace mode: ``(pulls, agents)`` greedy preference before the update."""
    loss: np.ndarray | None = None
    """Trace mode: ``(pulls, agents)`` ``|Q_new - Q_old|``."""
    q: np.ndarray | None = None
    """Trace mode: ``(pulls, agents, 2)`` Q after each pull."""
    window_stats: np.ndarray | None = None
    """With ``windows``: ``(agents, windows, 4)``, per agent and pull window: summed loss while
    preferring right, pulls preferring right, summed loss while preferring left, pulls preferring
    left (for intervals by resampling agents)."""

    @property
    def n_agents(self) -> int:
        return int(self.q_final.shape[0])

    @property
    def final_prefers_right(self) -> np.ndarray:
        """Greedy preference after the last pull, per agent."""
        return self.q_final[:, 1] > self.q_final[:, 0]

    @property
    def fraction_right(self) -> np.ndarray:
        """Per pull: fraction of agents whose greedy choice is right."""
        if self.n_right is None:
            raise ValueError("per-pull aggregates need record='summary' or 'trace'")
        return self.n_right / self.n_agents

    def mean_loss(self) -> tuple[np.ndarray, np.ndarray]:
        """Per pull: mean loss among agents preferring right, and among those preferring left.

        NaN where a group is empty.
        """
        if self.n_right is None or self.loss_sum_right is None or self.loss_sum_left is None:
            raise ValueError("per-pull aggregates need record='summary' or 'trace'")
        n_r = self.n_right.astype(np.float64)
        n_l = self.n_agents - n_r
        with np.errstate(invalid="ignore", divide="ignore"):
            right = np.where(n_r > 0, self.loss_sum_right / n_r, np.nan)
            left = np.where(n_l > 0, self.loss_sum_left / n_l, np.nan)
        return right, left


def root_key(seed: int | np.random.SeedSequence) -> tuple[np.uint64, np.uint64]:
    """Two 64-bit words from ``SeedSequence(seed)``: the key from which every agent's stream is made."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(check_int("seed", seed))
    words = ss.generate_state(2, np.uint64)
    return np.uint64(words[0]), np.uint64(words[1])


def simulate(
    config: TabularConfig,
    arms: BanditArms | Sequence[BanditArms],
    n_agents: int,
    n_pulls: int,
    seed: int | np.random.SeedSequence = 0,
    asrn: ASRNConfig | None = None,
    record: str = "summary",
    agent_offset: int = 0,
    windows: Sequence[tuple[int, int]] = (),
) -> FastRun:
    """Run ``n_agents`` independent tabular agents (per cell of ``arms``) for ``n_pulls`` pulls.

    Args:
        config: the learner (the semantics of :func:`asrn.learners.tabular.run_tabular`).
        arms: one bandit, or a sequence of bandits (cells), each played by ``n_agents`` agents.
        n_agents: agents per cell.
        n_pulls: pulls per agent.
        seed: root seed; agent ``g`` (global index) draws from its own stream made from
            ``(seed, g)``, so results depend on the seed only, never on the thread count.
        asrn: per-agent ASRN (``refit="frozen"`` only), or ``None`` for plain Q-learning.
        record: ``"final"``, ``"summary"`` or ``"trace"`` (see :data:`RECORD_MODES`).
        agent_offset: global index of the first agent, so that a grid run in chunks gives the
            same numbers as in one piece (pass the first cell's index times ``n_agents`` and
            the chunk's cells as ``arms``).
        windows: pull ranges ``[start, stop)`` over which per-agent loss sums by preference are
            kept (``summary``/``trace`` modes; see :attr:`FastRun.window_stats`).
    """
    n_agents = check_int("n_agents", n_agents, minimum=1)
    n_pulls = check_int("n_pulls", n_pulls, minimum=1)
    agent_offset = check_int("agent_offset", agent_offset, minimum=0)
    check_choice("record", record, RECORD_MODES)
    cells = [arms] if isinstance(arms, BanditArms) else list(arms)
    if not cells or not all(isinstance(c, BanditArms) for c in cells):
        raise ValueError("arms must be a BanditArms or a non-empty sequence of BanditArms")
    if agent_offset % n_agents:
        raise ValueError(f"agent_offset must be a multiple of n_agents ({n_agents}), got {agent_offset}")
    if asrn is not None and asrn.refit != "frozen":
        raise ValueError("the fast simulator supports refit='frozen' only; use TabularQAgent for 'window'")
    mu = np.array([c.mu for c in cells])
    sigma = np.array([c.sigma for c in cells])
    # The kernel finds an agent's cell as global_index // n_agents; shift the tables so that the
    # first simulated agent maps to row 0.
    first_cell = agent_offset // n_agents
    mu = np.concatenate([np.zeros((first_cell, 2)), mu]) if first_cell else mu
    sigma = np.concatenate([np.zeros((first_cell, 2)), sigma]) if first_cell else sigma
    total = len(cells) * n_agents
    mode = RECORD_MODES.index(record)
    if mode == 0:
        block = max(1, -(-total // _FINAL_BLOCKS))
    else:
        block = max(_SUMMARY_BLOCK, -(-total // _MAX_BLOCKS))
    n_blocks = -(-total // block)
    agg_shape = (n_blocks, n_pulls) if mode >= 1 else (0, 0)
    trace_shape = (total, n_pulls) if mode == 2 else (0, 0)
    q_final = np.empty((total, 2))
    n_right = np.zeros(agg_shape, dtype=np.int64)
    loss_right = np.zeros(agg_shape)
    loss_left = np.zeros(agg_shape)
    tr_reward = np.empty(trace_shape)
    tr_right = np.empty(trace_shape, dtype=np.bool_)
    tr_loss = np.empty(trace_shape)
    tr_q = np.empty((*trace_shape, 2))
    win = np.array([[check_int("window start", lo), check_int("window stop", hi)] for lo, hi in windows])
    win = win.astype(np.int64).reshape(-1, 2)
    if win.size and mode == 0:
        raise ValueError("windows need record='summary' or 'trace'")
    win_stats = np.zeros((total if win.size else 0, win.shape[0], 4))
    on = asrn is not None
    cfg = asrn if asrn is not None else ASRNConfig(calibration=1, n_bins=1)
    root0, root1 = root_key(seed)
    # Blocks are handed to threads a few at a time, not in one static share each: on a busy
    # machine a thread that is descheduled then holds up only a few blocks. The partition into
    # blocks, and so every number, stays the same.
    with numba.parallel_chunksize(_CHUNK):
        _simulate_kernel(
            mu,
            sigma,
            n_agents,
            agent_offset,
            n_pulls,
            config.alpha,
            config.gamma,
            config.epsilon,
            config.epsilon_decay,
            config.bootstrap == "max",
            _INITS[config.init],
            config.init_scale,
            on,
            cfg.calibration,
            cfg.n_bins,
            cfg.wait,
            cfg.binning == "uniform",
            root0,
            root1,
            block,
            mode,
            _ZIG_X,
            _ZIG_RATIO,
            _ZIG_F,
            _ZIG_R,
            q_final,
            n_right,
            loss_right,
            loss_left,
            tr_reward,
            tr_right,
            tr_loss,
            tr_q,
            win,
            win_stats,
        )
    if mode == 0:
        return FastRun(q_final, None, None, None)
    # Block partial sums combined in block order: the same numbers for any thread count.
    sums = [np.zeros(n_pulls), np.zeros(n_pulls)]
    for b in range(n_blocks):
        sums[0] += loss_right[b]
        sums[1] += loss_left[b]
    stats = win_stats if win.size else None
    run = FastRun(q_final, n_right.sum(axis=0), sums[0], sums[1], window_stats=stats)
    if mode == 2:
        run = FastRun(
            q_final,
            run.n_right,
            run.loss_sum_right,
            run.loss_sum_left,
            reward=tr_reward.T.copy(),
            prefers_right=tr_right.T.copy(),
            loss=tr_loss.T.copy(),
            q=tr_q.transpose(1, 0, 2).copy(),
            window_stats=stats,
        )
    return run


def fast_fit(v: np.ndarray, r: np.ndarray, n_bins: int = 10, binning: str = "quantile"):
    """The in-kernel ASRN fit on rows of ``(v, r)``: ``(edges, S, N)``, each ``(rows, n_bins)``.

    Exposed so that it can be checked against :func:`asrn.scheme.fit`.
    """
    v = np.ascontiguousarray(np.atleast_2d(v), dtype=np.float64)
    r = np.ascontiguousarray(np.atleast_2d(r), dtype=np.float64)
    n_bins = check_int("n_bins", n_bins, minimum=1)
    check_choice("binning", binning, ("quantile", "uniform"))
    if v.shape != r.shape or v.shape[-1] < n_bins:
        raise ValueError(f"v and r must have one shape with at least n_bins samples per row, got {v.shape}")
    return _fit_kernel(v, r, n_bins, binning == "uniform")


def fast_normals(seed: int, n_streams: int, n_draws: int) -> np.ndarray:
    """Standard normal draws of the kernel's generator, ``(n_streams, n_draws)`` (for tests)."""
    root0, root1 = root_key(seed)
    return _normals_kernel(root0, root1, n_streams, n_draws, _ZIG_X, _ZIG_RATIO, _ZIG_F, _ZIG_R)


def set_threads(n: int) -> None:
    """Set numba's thread count (results do not depend on it)."""
    numba.set_num_threads(check_int("threads", n, minimum=1))
