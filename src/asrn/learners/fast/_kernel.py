"""The simulation kernel: many independent tabular agents on k-armed bandits, with per-agent ASRN.

One agent's run is a sequence of *segments*: stretches of pulls in which neither the scheme's
phase nor the arms' piece changes. A segment runs in a tight loop of one kind (see the phase
codes below), each loop the same inlined pull-and-update (:func:`_pull`) with its kind a
constant, so that no pull tests which phase it is in. Between segments the agent fits ASRN (at the
end of a calibration, or of a refit interval) or moves to the arms' next piece.

Settings arrive packed in named tuples (:class:`Learner`, :class:`Arms`, :class:`Scheme`,
:class:`Streams`, :class:`Records`), which numba passes as plain structs.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import literally, njit, prange

from asrn._scheme_kernels import bin_of
from asrn.learners.fast._bins import count_at_or_below
from asrn.learners.fast._kernel_fit import fit_into
from asrn.learners.fast._rng import normal, seed_agent, uniform

PLAIN, RECORD, NOISED, NOISED_RECORD = 0, 1, 2, 3
"""Segment kinds: rewards pass unchanged; pass unchanged and are recorded for a fit; are noised;
are noised and recorded (the moving window)."""
PADDED_EDGES = 16
"""With at most this many bins the kernels keep the edges in an array of this length padded with +inf."""
ANY_KIND = -1
"""A :func:`_pulls` compiled for every segment kind, read at run time (the ``full`` records)."""
FROZEN, WINDOW, PERIODIC = 0, 1, 2
"""Refit strategies (:data:`asrn.scheme.REFITS`)."""
INIT_TABLE, INIT_ZEROS, INIT_RANDOM = 0, 1, 2


class Learner(NamedTuple):
    alpha: float
    gamma: float
    eps0: float
    decay: float
    init_mode: int
    init_scale: float
    q_init: np.ndarray
    """``(cells, k)``: the starting Q of every agent of a cell with ``init_mode == INIT_TABLE``."""
    eps_min: float
    """Epsilon decays only while above this floor."""
    reboot_eps: bool
    """At each reboot of a periodic scheme: epsilon back to ``eps0``."""
    reboot_alpha: float
    """At each reboot of a periodic scheme: alpha times this factor."""


class Arms(NamedTuple):
    mu: np.ndarray
    """``(cells, pieces, k)``: arm means of each piece."""
    sigma: np.ndarray
    """``(cells, pieces, k)``: arm standard deviations of each piece."""
    starts: np.ndarray
    """``(pieces,)`` int64: first pull of each piece; ``starts[0] == 0``."""
    drift: float
    """Standard deviation of every arm mean's random-walk step after each pull (0: none)."""
    agents_per_cell: int


class Scheme(NamedTuple):
    on: bool
    calibration: int
    n_bins: int
    wait: int
    uniform: bool
    refit: int
    capacity: int
    """Pairs a fit uses: ``calibration``, or the window."""
    interval: int
    """``WINDOW``: noised rewards between refits."""
    period: int
    """``PERIODIC``: rewards from one calibration's start to the next."""
    uniform_sigma: float
    """>= 0: the ``uniform_sigma`` control, every bin's noise this one sigma; < 0: ASRN's ``N_b``."""


class Streams(NamedTuple):
    root0: np.uint64
    root1: np.uint64
    agent_offset: int
    """Global index of the first agent simulated (for chunked runs)."""


class Records(NamedTuple):
    mode: int
    """0 final, 1 summary, 2 trace."""
    block_size: int
    stride: int
    """Pulls per summary bin."""
    track_best: bool
    q_final: np.ndarray  # (agents, k)
    best_final: np.ndarray  # (agents,) the best arm after the last pull
    n_right: np.ndarray  # (blocks, bins): greedy choice is arm 1
    loss_right: np.ndarray  # (blocks, bins)
    loss_left: np.ndarray  # (blocks, bins)
    n_best: np.ndarray  # (blocks, bins) with track_best: greedy choice is the current best arm
    regret: np.ndarray  # (blocks, bins) with track_best: mu_best - mu_arm
    tr_reward: np.ndarray  # (agents, pulls), mode 2
    tr_greedy: np.ndarray  # (agents, pulls)
    tr_loss: np.ndarray  # (agents, pulls)
    tr_q: np.ndarray  # (agents, pulls, k)
    windows: np.ndarray  # (W, 2) [start, stop) pull ranges
    win_stats: np.ndarray  # (agents, W, 4): loss sum right, n right, loss sum left, n left
    agent_right: np.ndarray  # (agents,) int: pulls at which the greedy choice before the pull was arm 1
    agent_gain: np.ndarray  # (agents,): summed raw reward of the game


@njit
def _argmax(x, k):
    """Index of the largest of ``x[:k]``, ties to the lowest index (the two-armed rule)."""
    best = 0
    for j in range(1, k):
        if x[j] > x[best]:
            best = j
    return best


@njit(inline="always")
def _row(x, i):
    """Row ``i`` of ``x``; row 0 (a view nothing reads) where ``x`` is empty."""
    return x[max(min(i, x.shape[0] - 1), 0)]


@njit
def _pulls(full, two, lit_kind, boot_max, seg, st, lr, rec, buf, edges, noise):
    """Pulls ``t0 .. t1 - 1`` of one segment kind: the one pull-and-update of every phase.

    ``seg`` is ``(kind, t0, t1, blk, a, drift, n_bins)``: the segment, the agent's block and local
    index, the arms' drift and the scheme's bins; ``st`` is the agent's state ``(eps, s0, s1, s2,
    s3, best, best_mu, count, alpha, n_right, gain)``, returned updated.

    Four arguments are compile-time constants (numba compiles one version per combination that
    :func:`_run_agent` calls): ``full`` adds what the common runs do not need (pull windows,
    traces, drift and the best-arm records); ``two`` compiles the two-armed case apart, its Q
    table and arms in registers; ``lit_kind`` is the segment kind itself (a loop of rewards passed
    unchanged has none of the scheme's work, a noised one does not test whether it records), or
    :data:`ANY_KIND` (the ``full`` versions: the kind read at run time, a predicted branch);
    ``boot_max`` bootstraps from the best arm, else from the pulled one. Arrays are taken out of
    the tuples once, before the loop, and the loop calls no function that takes an
    array: numba would count references to it on every pull.
    """
    literally(full)
    literally(two)
    literally(lit_kind)
    literally(boot_max)
    kind, t0, t1, blk, a, drift, n_bins = seg
    if lit_kind != ANY_KIND:
        kind = lit_kind
    eps, s0, s1, s2, s3, best, best_mu, count, alpha, n_good, gain = st
    q, mu, sd, vbuf, rbuf = buf
    k = 2 if two else q.shape[0]
    cap = vbuf.shape[0]
    gamma, decay, eps_min = lr.gamma, lr.decay, lr.eps_min
    noised = kind >= NOISED
    recording = kind == RECORD or kind == NOISED_RECORD
    mode, stride, track_best = rec.mode, rec.stride, full and rec.track_best
    # The block's rows of the partial sums, indexed below by an unsigned bin: no wraparound of
    # negative indices on every pull.
    n_right, loss_right, loss_left = _row(rec.n_right, blk), _row(rec.loss_right, blk), _row(rec.loss_left, blk)
    n_best, regret = _row(rec.n_best, blk), _row(rec.regret, blk)
    windows, win_stats = rec.windows, rec.win_stats
    tr_reward, tr_greedy, tr_loss, tr_q = rec.tr_reward, rec.tr_greedy, rec.tr_loss, rec.tr_q
    # With two arms the Q table and the arms also live in registers (the arrays stay the record):
    # this takes the array loads off the chain of dependent work from one pull to the next.
    q0, q1, mu0, mu1, sd0, sd1 = q[0], q[1], mu[0], mu[1], sd[0], sd[1]
    for t in range(t0, t1):
        if eps > eps_min:
            eps *= decay
        # Act: greedy is the highest Q (ties to the lowest index); one uniform decides both
        # whether to explore and, as u / eps is then uniform on [0, 1), which of k equal parts
        # (counted from the top, which keeps the two-armed draws).
        if two:
            greedy = 1 if q1 > q0 else 0
        else:
            greedy = 0
            for j in range(1, k):
                if q[j] > q[greedy]:
                    greedy = j
        u, s0, s1, s2, s3 = uniform(s0, s1, s2, s3)
        if two:
            # The arm of the k-armed rule below for k = 2 (arm 1 where u * 2 / eps < 1), chosen by
            # branches and without its division: greedy rarely changes, so the branches are
            # predicted and Q's chain from pull to pull waits on neither. For doubles u < eps the
            # rounded quotient u * 2 / eps is below 1 exactly when u < eps / 2 (both scalings by 2
            # are exact), so the arm is the same.
            if u < eps:
                arm = 1 if u < 0.5 * eps else 0
            else:
                arm = greedy
            if arm == 1:
                q_a, mu_a, sd_a = q1, mu1, sd1
            else:
                q_a, mu_a, sd_a = q0, mu0, sd0
        else:
            arm = k - 1 - min(int(u * k / eps), k - 1) if u < eps else greedy
            q_a, mu_a, sd_a = q[arm], mu[arm], sd[arm]
        # The raw reward and v = |alpha * delta| from it (paper eq. 1).
        r = mu_a
        if sd_a > 0.0:
            z, s0, s1, s2, s3 = normal(s0, s1, s2, s3)
            r = r + sd_a * z
        boot = q_a
        if boot_max:
            if two:
                boot = max(q0, q1)
            else:
                for j in range(k):
                    boot = max(boot, q[j])
        rest = gamma * boot - q_a
        v = abs(alpha * (r + rest))
        # ASRN: record the pair, or learn from r' ~ Normal(r, N_b^2), b the bin of v (eq. 4).
        r_used = r
        if noised:
            if n_bins <= PADDED_EDGES:
                # The bin rule of bin_of over edges padded with +inf to a fixed length, edges 1..7
                # and 8..15 each in one vector compare (_bins). The padding is never <= a finite v,
                # so the bin is the same.
                b = count_at_or_below(edges, 0, v, 0xFE) + count_at_or_below(edges, 8, v, 0xFF)
            else:
                b = bin_of(v, edges, n_bins)
            # The noise draw is made before the test and kept only where N_b > 0 (the generator
            # moves on only then, as if drawn under the test): the draw waits on nothing, and a
            # bin with no noise (the noisiest bin's N_b is 0) costs no mispredicted branch.
            z, n0, n1, n2, n3 = normal(s0, s1, s2, s3)
            n_b = noise[b]
            drawn = n_b > 0.0
            s0, s1, s2, s3 = (n0, n1, n2, n3) if drawn else (s0, s1, s2, s3)
            r_used = r + n_b * z if drawn else r
        if recording:
            vbuf[count % cap] = v
            rbuf[count % cap] = r
            count += 1
        step = alpha * (r_used + rest)
        if two:
            q0, q1 = (q0, q_a + step) if arm == 1 else (q_a + step, q1)
        else:
            q[arm] = q_a + step
        loss = abs(step)
        n_good += greedy == 1
        gain += r
        # Records: block partial sums, per-agent window sums, traces.
        if mode >= 1:
            tb = np.uint64(t if stride == 1 else t // stride)
            if greedy == 1:
                n_right[tb] += 1
                loss_right[tb] += loss
            else:
                loss_left[tb] += loss
            if track_best:
                n_best[tb] += greedy == best
                regret[tb] += best_mu - mu_a
            for w in range(windows.shape[0] if full else 0):
                if windows[w, 0] <= t < windows[w, 1]:
                    c = 0 if greedy == 1 else 2
                    win_stats[a, w, c] += loss
                    win_stats[a, w, c + 1] += 1.0
            if full and mode == 2:
                tr_reward[a, t] = r
                tr_greedy[a, t] = greedy
                tr_loss[a, t] = loss
                if two:
                    tr_q[a, t, 0], tr_q[a, t, 1] = q0, q1
                else:
                    for j in range(k):
                        tr_q[a, t, j] = q[j]
        if full and drift > 0.0:
            # The reward came from the current means; then every mean takes its step, in arm order.
            for j in range(k):
                z, s0, s1, s2, s3 = normal(s0, s1, s2, s3)
                mu[j] += drift * z
            best = 0
            for j in range(1, k):
                if mu[j] > mu[best]:
                    best = j
            best_mu = mu[best]
            mu0, mu1 = mu[0], mu[1]
    if two:
        q[0], q[1] = q0, q1
    return eps, s0, s1, s2, s3, best, best_mu, count, alpha, n_good, gain


@njit(inline="always")
def _phase(t, n_pulls, sc):
    """The scheme's phase holding pull ``t``: ``(kind, end, fit at its end)``.

    Wait ``W`` rewards unchanged; ``K`` recorded; the fit happens at the next reward, which passes
    unchanged; then noised: for good (frozen), until ``P`` rewards after the calibration began,
    when it starts over (periodic), or in intervals each ending in a refit on the last pairs
    (window).
    """
    if not sc.on:
        return PLAIN, n_pulls, False
    if t < sc.wait:
        return PLAIN, sc.wait, False
    start = sc.wait
    if sc.refit == PERIODIC:
        start = t - (t - sc.wait) % sc.period
    c = t - start
    if c < sc.calibration:
        return RECORD, start + sc.calibration, True
    if c == sc.calibration:
        return PLAIN, t + 1, False
    if sc.refit == FROZEN:
        return NOISED, n_pulls, False
    if sc.refit == PERIODIC:
        return NOISED, start + sc.period, False
    first = start + sc.calibration + 1
    return NOISED_RECORD, first + ((t - first) // sc.interval + 1) * sc.interval, True


@njit
def _fit_buffer(vbuf, rbuf, count, sc, edges, noise):
    """Fit on the last ``min(count, capacity)`` recorded pairs, in arrival order."""
    cap = vbuf.shape[0]
    if count <= cap:
        fit_into(vbuf[:count], rbuf[:count], sc.n_bins, sc.uniform, edges, noise)
        return
    first = count % cap
    v = np.concatenate((vbuf[first:], vbuf[:first]))
    r = np.concatenate((rbuf[first:], rbuf[:first]))
    fit_into(v, r, sc.n_bins, sc.uniform, edges, noise)


@njit
def _fit(vbuf, rbuf, count, sc, edges, noise):
    """The fit at the end of a calibration or refit interval (``noise[b]`` is ``N_b`` or the control's sigma)."""
    _fit_buffer(vbuf, rbuf, count, sc, edges, noise)
    if sc.uniform_sigma >= 0.0:
        noise[:] = sc.uniform_sigma


@njit
def _init_agent(g, cell, lr, seeds, q):
    """The agent's generator state, after drawing its initial Q (``INIT_RANDOM``) into ``q``."""
    s0, s1, s2, s3 = seed_agent(seeds.root0, seeds.root1, g)
    for j in range(q.shape[0]):
        if lr.init_mode == INIT_TABLE:
            q[j] = lr.q_init[cell, j]
        elif lr.init_mode == INIT_ZEROS:
            q[j] = 0.0
        else:
            z, s0, s1, s2, s3 = normal(s0, s1, s2, s3)
            q[j] = lr.init_scale * z
    return s0, s1, s2, s3


@njit
def _run_agent(a, blk, n_pulls, lr, arms, sc, seeds, rec, buf, edges, noise, full, two, on, boot_max):
    """All pulls of agent ``a`` (local index): segments of constant phase and piece.

    ``full``, ``two``, ``on`` (ASRN on) and ``boot_max`` are compile-time constants chosen by the
    entry kernel (:data:`KERNELS`), so that only the variants of :func:`_pulls` a run needs are
    compiled.
    """
    literally(full)
    literally(two)
    literally(on)
    literally(boot_max)
    q, mu, sd, vbuf, rbuf = buf
    k = q.shape[0]
    g = seeds.agent_offset + a
    cell = g // arms.agents_per_cell
    s0, s1, s2, s3 = _init_agent(g, cell, lr, seeds, q)
    mu[:] = arms.mu[cell, 0]
    sd[:] = arms.sigma[cell, 0]
    best = _argmax(mu, k)
    # Explicit integer types keep one signature for every call of _pulls.
    st = (lr.eps0, s0, s1, s2, s3, np.int64(best), mu[best], np.int64(0), lr.alpha, np.int64(0), 0.0)
    n_pieces = arms.starts.shape[0]
    piece, t = 0, np.int64(0)
    while t < n_pulls:
        if sc.on and sc.refit == PERIODIC and t > sc.wait and (t - sc.wait) % sc.period == 0:
            # A reboot: the scheme's procedure starts over at this pull's reward (a segment starts
            # here), and before the pull's choice the learner resets epsilon and scales alpha.
            eps = lr.eps0 if lr.reboot_eps else st[0]
            st = (eps, st[1], st[2], st[3], st[4], st[5], st[6], st[7], st[8] * lr.reboot_alpha, st[9], st[10])
        kind, phase_end, fit_after = _phase(t, n_pulls, sc)
        switch = arms.starts[piece + 1] if piece + 1 < n_pieces else n_pulls
        end = min(phase_end, switch, n_pulls)
        seg = (kind, t, end, blk, a, arms.drift, sc.n_bins)
        if full:
            if two:
                st = _pulls(True, True, ANY_KIND, boot_max, seg, st, lr, rec, buf, edges, noise)
            else:
                st = _pulls(True, False, ANY_KIND, boot_max, seg, st, lr, rec, buf, edges, noise)
        elif not on or kind == PLAIN:
            if two:
                st = _pulls(False, True, PLAIN, boot_max, seg, st, lr, rec, buf, edges, noise)
            else:
                st = _pulls(False, False, PLAIN, boot_max, seg, st, lr, rec, buf, edges, noise)
        elif two:
            if kind == NOISED:
                st = _pulls(False, True, NOISED, boot_max, seg, st, lr, rec, buf, edges, noise)
            elif kind == RECORD:
                st = _pulls(False, True, RECORD, boot_max, seg, st, lr, rec, buf, edges, noise)
            else:
                st = _pulls(False, True, NOISED_RECORD, boot_max, seg, st, lr, rec, buf, edges, noise)
        elif kind == NOISED:
            st = _pulls(False, False, NOISED, boot_max, seg, st, lr, rec, buf, edges, noise)
        elif kind == RECORD:
            st = _pulls(False, False, RECORD, boot_max, seg, st, lr, rec, buf, edges, noise)
        else:
            st = _pulls(False, False, NOISED_RECORD, boot_max, seg, st, lr, rec, buf, edges, noise)
        if fit_after and end == phase_end:
            _fit(vbuf, rbuf, st[7], sc, edges, noise)
            if sc.refit != WINDOW:
                st = (st[0], st[1], st[2], st[3], st[4], st[5], st[6], np.int64(0), st[8], st[9], st[10])
        if end == switch and piece + 1 < n_pieces:
            piece += 1
            mu[:] = arms.mu[cell, piece]
            sd[:] = arms.sigma[cell, piece]
            best = _argmax(mu, k)
            st = (st[0], st[1], st[2], st[3], st[4], np.int64(best), mu[best], st[7], st[8], st[9], st[10])
        t = end
    rec.q_final[a] = q
    rec.best_final[a] = st[5]
    rec.agent_right[a] = st[9]
    rec.agent_gain[a] = st[10]


# One entry kernel per combination of the compile-time flags (full records, two arms, ASRN on,
# bootstrap from the best arm): a run compiles, or loads from numba's cache, only the one it uses.
# Their bodies are the same loop over blocks, written out once per combination because numba
# caches only functions defined at module level. The bootstrap is a flag of its own because, read
# at run time, it compiles to a select that keeps every pull waiting on max Q even when Q of the
# pulled arm is the target (the reference program's bootstrap, every figure of the paper).


@njit(parallel=True, cache=True)
def _kernel_k_off(n_pulls, lr, arms, sc, seeds, rec):
    for blk in prange(_n_blocks(rec)):
        _run_block(np.int64(blk), n_pulls, lr, arms, sc, seeds, rec, False, False, False, False)


@njit(parallel=True, cache=True)
def _kernel_k_off_max(n_pulls, lr, arms, sc, seeds, rec):
    for blk in prange(_n_blocks(rec)):
        _run_block(np.int64(blk), n_pulls, lr, arms, sc, seeds, rec, False, False, False, True)


@njit(parallel=True, cache=True)
def _kernel_k_on(n_pulls, lr, arms, sc, seeds, rec):
    for blk in prange(_n_blocks(rec)):
        _run_block(np.int64(blk), n_pulls, lr, arms, sc, seeds, rec, False, False, True, False)


@njit(parallel=True, cache=True)
def _kernel_k_on_max(n_pulls, lr, arms, sc, seeds, rec):
    for blk in prange(_n_blocks(rec)):
        _run_block(np.int64(blk), n_pulls, lr, arms, sc, seeds, rec, False, False, True, True)


@njit(parallel=True, cache=True)
def _kernel_2_off(n_pulls, lr, arms, sc, seeds, rec):
    for blk in prange(_n_blocks(rec)):
        _run_block(np.int64(blk), n_pulls, lr, arms, sc, seeds, rec, False, True, False, False)


@njit(parallel=True, cache=True)
def _kernel_2_off_max(n_pulls, lr, arms, sc, seeds, rec):
    for blk in prange(_n_blocks(rec)):
        _run_block(np.int64(blk), n_pulls, lr, arms, sc, seeds, rec, False, True, False, True)


@njit(parallel=True, cache=True)
def _kernel_2_on(n_pulls, lr, arms, sc, seeds, rec):
    for blk in prange(_n_blocks(rec)):
        _run_block(np.int64(blk), n_pulls, lr, arms, sc, seeds, rec, False, True, True, False)


@njit(parallel=True, cache=True)
def _kernel_2_on_max(n_pulls, lr, arms, sc, seeds, rec):
    for blk in prange(_n_blocks(rec)):
        _run_block(np.int64(blk), n_pulls, lr, arms, sc, seeds, rec, False, True, True, True)


@njit(parallel=True, cache=True)
def _kernel_k_full(n_pulls, lr, arms, sc, seeds, rec):
    for blk in prange(_n_blocks(rec)):
        _run_block(np.int64(blk), n_pulls, lr, arms, sc, seeds, rec, True, False, True, False)


@njit(parallel=True, cache=True)
def _kernel_k_full_max(n_pulls, lr, arms, sc, seeds, rec):
    for blk in prange(_n_blocks(rec)):
        _run_block(np.int64(blk), n_pulls, lr, arms, sc, seeds, rec, True, False, True, True)


@njit(parallel=True, cache=True)
def _kernel_2_full(n_pulls, lr, arms, sc, seeds, rec):
    for blk in prange(_n_blocks(rec)):
        _run_block(np.int64(blk), n_pulls, lr, arms, sc, seeds, rec, True, True, True, False)


@njit(parallel=True, cache=True)
def _kernel_2_full_max(n_pulls, lr, arms, sc, seeds, rec):
    for blk in prange(_n_blocks(rec)):
        _run_block(np.int64(blk), n_pulls, lr, arms, sc, seeds, rec, True, True, True, True)


KERNELS = {
    (False, False, False, False): _kernel_k_off,
    (False, False, False, True): _kernel_k_off_max,
    (False, False, True, False): _kernel_k_on,
    (False, False, True, True): _kernel_k_on_max,
    (False, True, False, False): _kernel_2_off,
    (False, True, False, True): _kernel_2_off_max,
    (False, True, True, False): _kernel_2_on,
    (False, True, True, True): _kernel_2_on_max,
    (True, False, True, False): _kernel_k_full,
    (True, False, True, True): _kernel_k_full_max,
    (True, True, True, False): _kernel_2_full,
    (True, True, True, True): _kernel_2_full_max,
}
"""``(full, two, on, bootstrap max) -> entry kernel``; full records compile with the scheme either way (on)."""


def kernel_for(full: bool, two: bool, on: bool, boot_max: bool = False):
    """The entry kernel of a run: every agent of ``rec.q_final``, in blocks of ``rec.block_size``
    run in parallel; each block owns its rows of the partial sums, so the result does not depend on
    the threads. ``full``: pull windows, traces, drift or best-arm records; ``two``: two arms;
    ``on``: ASRN on; ``boot_max``: the learner bootstraps from the best arm (``"max"``)."""
    return KERNELS[(bool(full), bool(two), bool(on) or bool(full), bool(boot_max))]


@njit(inline="always")
def _n_blocks(rec):
    return (rec.q_final.shape[0] + rec.block_size - 1) // rec.block_size


@njit
def _run_block(blk, n_pulls, lr, arms, sc, seeds, rec, full, two, on, boot_max):
    """The agents of one block, one after the other, sharing the block's work arrays."""
    literally(full)
    literally(two)
    literally(on)
    literally(boot_max)
    k = rec.q_final.shape[1]
    n_agents, bs = rec.q_final.shape[0], rec.block_size
    buf = (np.empty(k), np.empty(k), np.empty(k), np.empty(sc.capacity), np.empty(sc.capacity))
    # The fit writes the first n_bins edges; the rest stay +inf (see PADDED_EDGES).
    edges = np.full(max(sc.n_bins, PADDED_EDGES), np.inf)
    noise = np.zeros(sc.n_bins)
    for a in range(blk * bs, min((blk + 1) * bs, n_agents)):
        _run_agent(a, blk, n_pulls, lr, arms, sc, seeds, rec, buf, edges, noise, full, two, on, boot_max)
