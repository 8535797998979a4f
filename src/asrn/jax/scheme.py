"""ASRN as pure JAX: immutable state, pure functions, an explicit key (SPEC sections 1 and 10).

The same scheme as :class:`asrn.scheme.ASRN` (paper eqs. 1-4), written so that a whole training
run, with its scheme, compiles under one ``jit`` and maps over seeds and conditions with ``vmap``:

- the state is data (:class:`SchemeState`): a calibration buffer of fixed size ``K``, integer
  counters, the fitted edges and per-bin noise, nothing that changes shape;
- :func:`apply` handles a batch of ``(v_t, r_t)`` in arrival order, exactly as :class:`asrn.scheme.ASRN`
  handles the same stream: ``wait`` rewards pass unrecorded, ``K`` are recorded and pass, the
  ``(K+1)``-th passes unchanged and triggers the fit (the reference program's calibration
  boundary), every later one is noised by the bin of its ``v``. A batch may straddle any of these
  boundaries, and with ``refit="periodic"`` the procedure starts over every ``P`` rewards;
- a condition is data, not code (:class:`NoiseParams`): the noise std of a reward is
  ``asrn_scale * N_b + uniform_sigma`` in the apply phase, plus ``always_sigma`` on every reward,
  so none, asrn, uniform-matched, the paper's uniform and every dose ``c`` of SPEC 10 share one
  compiled program.

The fit (a sort of the ``K`` pairs) runs only in the call that reaches the boundary, also under
``vmap``: a plain ``lax.cond`` on a per-seed predicate would run the sort on every call there.
Seeds in lockstep reach the boundary in the same call, so one sort per boundary serves them all.

Floats are float32 (SPEC 10): edges are the recorded ``v`` themselves, so bins and phases equal
the float64 reference's on a float32 stream; ``S_b`` and ``N_b`` agree to float32 rounding.
Inputs are not checked inside ``jit`` (nothing can raise there): a non-finite ``v`` or ``r``, or a
negative ``v``, makes that reward's ``r_used`` NaN, so the learner's loss shows it at once. The
scheme is not differentiable (its outputs are targets): inputs go through ``stop_gradient``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_batching import custom_vmap

from asrn._validate import check_choice, check_int, check_real

REFITS = ("frozen", "periodic")
CONDITIONS = ("none", "asrn", "uniform-matched", "uniform")
PAPER_UNIFORM_SIGMA = 0.1
"""The paper's "reward noising, sigma = 0.1" baseline."""

WAIT, CALIBRATION, FIT, APPLY = 0, 1, 2, 3
"""Phase codes of a reward (:func:`phases`); ``FIT`` is the reward at the calibration boundary."""

_INT32_MAX = int(np.iinfo(np.int32).max)


@dataclass(frozen=True, kw_only=True)
class SchemeParams:
    """The scheme's settings: static under ``jit`` (frozen, hashable), checked at construction.

    The same meaning as the fields of :class:`asrn.scheme.ASRNConfig` (quantile binning, the
    reference program's); ``refit="window"`` and equal-width binning have no JAX form yet.
    """

    calibration: int = 1000
    """K: rewards recorded before the fit; the buffer holds exactly K pairs."""
    n_bins: int = 10
    """B: number of bins; needs K >= B."""
    wait: int = 0
    """Rewards passed through unrecorded before the first calibration."""
    refit: str = "frozen"
    """``"frozen"``: fit once (the paper). ``"periodic"``: every ``period`` rewards, counted from
    the start of a calibration, the procedure starts over (K recorded, one passed, then noise)."""
    period: int | None = None
    """With ``refit="periodic"`` (required there): ``P > K + 1`` rewards from the start of one
    calibration to the start of the next, so that each cycle noises at least one reward."""

    def __post_init__(self) -> None:
        check_int("n_bins", self.n_bins, minimum=1, strict=True)
        check_int("calibration", self.calibration, minimum=self.n_bins, strict=True)
        check_int("wait", self.wait, minimum=0, strict=True)
        check_choice("refit", self.refit, REFITS)
        if self.refit == "periodic":
            if self.period is None:
                raise ValueError("refit='periodic' needs period (rewards between calibrations, > calibration + 1)")
            check_int("period", self.period, minimum=self.calibration + 2, strict=True)
        elif self.period is not None:
            raise ValueError(f"period applies to refit='periodic' only; refit is {self.refit!r}")
        # The counters are int32: a cycle must fit in them with room for a batch.
        if self.wait + (self.period or self.calibration) > 2**30:
            raise ValueError("wait + period (or calibration) must be <= 2**30 (int32 counters)")

    @classmethod
    def from_config(cls, config: Any) -> SchemeParams:
        """The JAX form of an :class:`asrn.scheme.ASRNConfig` (``ValueError`` for what it lacks)."""
        if config.binning != "quantile":
            raise ValueError(f"the JAX scheme bins by quantile only, got binning={config.binning!r}")
        if config.uniform_sigma is not None:
            raise ValueError("uniform_sigma is a condition in the JAX scheme: use noise_params('uniform-matched', ...)")
        return cls(
            calibration=config.calibration,
            n_bins=config.n_bins,
            wait=config.wait,
            refit=config.refit,
            period=config.period,
        )


class SchemeState(NamedTuple):
    """One scheme's state: arrays only, so that ``vmap`` maps it and a ``lax.scan`` carries it."""

    v_buf: jax.Array
    """f32[K]: the current calibration's update magnitudes, in arrival order."""
    r_buf: jax.Array
    """f32[K]: their raw rewards."""
    count: jax.Array
    """i32: rewards seen in the current cycle, the wait included (a restarted cycle begins at
    ``wait``, as the wait happens once); saturates at 2**31 - 1 with ``refit="frozen"``."""
    edges: jax.Array
    """f32[B]: the last fit's lower bin edges ``e_b`` (zeros before the first fit)."""
    noise: jax.Array
    """f32[B]: the last fit's ``N_b = sqrt(S_max^2 - S_b^2)`` (paper eq. 3)."""
    fitted: jax.Array
    """bool: the current cycle is in its apply phase (the fit above is the one in use)."""
    n_noised: jax.Array
    """i32: rewards noised so far (every apply-phase reward, and every reward if ``always_sigma > 0``)."""
    noise_sq_sum: jax.Array
    """f32: sum of the noise variances added to them (:func:`rms`)."""


class NoiseParams(NamedTuple):
    """A condition as numbers (SPEC 10): the noise std of a reward is
    ``asrn_scale * N_b(bin(v)) + uniform_sigma`` in the apply phase, plus ``always_sigma`` on every
    reward from the first. Leaves are f32 scalars, or f32[N] to ``vmap`` over conditions."""

    asrn_scale: Any
    """The factor on ASRN's ``N_b``: 1 for asrn, ``c`` for a dose ``c``."""
    uniform_sigma: Any
    """One sigma for every apply-phase reward: the uniform-matched control (SPEC 7)."""
    always_sigma: Any
    """One sigma for every reward, the scheme's phases ignored: the paper's uniform baseline."""


def noise_params(condition: str, amount: float = 1.0, sigma_matched: float = math.nan) -> NoiseParams:
    """The numbers of a condition at a dose ``amount`` (SPEC 10).

    ``none`` is (0, 0, 0); ``asrn`` (amount, 0, 0); ``uniform-matched`` (0, amount * sigma_matched, 0),
    with ``sigma_matched`` the RMS noise ASRN added at amount 1 (:func:`pooled_rms`); the paper's
    ``uniform`` (0, 0, 0.1 * amount). So at each amount asrn and uniform-matched add the same average
    noise, and only its allocation over bins differs.
    """
    check_choice("condition", condition, CONDITIONS)
    amount = check_real("amount", amount, low=0.0)
    scale = uniform = always = 0.0
    if condition == "asrn":
        scale = amount
    elif condition == "uniform-matched":
        if isinstance(sigma_matched, (int, float)) and math.isnan(sigma_matched):
            raise ValueError("condition 'uniform-matched' needs sigma_matched (the RMS noise ASRN added)")
        uniform = amount * check_real("sigma_matched", sigma_matched, low=0.0)
    elif condition == "uniform":
        always = amount * PAPER_UNIFORM_SIGMA
    return NoiseParams(np.float32(scale), np.float32(uniform), np.float32(always))


def stack_noise_params(conditions: Any) -> NoiseParams:
    """Several :class:`NoiseParams` as one with leaves f32[N], the axis ``vmap`` maps over."""
    conditions = list(conditions)
    if not conditions:
        raise ValueError("stack_noise_params needs at least one NoiseParams")
    return NoiseParams(*(np.asarray(leaf, dtype=np.float32) for leaf in zip(*conditions, strict=True)))


def init(params: SchemeParams) -> SchemeState:
    """The state before the first reward: empty buffer, no fit, counters at zero."""
    K, B = params.calibration, params.n_bins
    return SchemeState(
        v_buf=jnp.zeros(K, jnp.float32),
        r_buf=jnp.zeros(K, jnp.float32),
        count=jnp.zeros((), jnp.int32),
        edges=jnp.zeros(B, jnp.float32),
        noise=jnp.zeros(B, jnp.float32),
        fitted=jnp.zeros((), bool),
        n_noised=jnp.zeros((), jnp.int32),
        noise_sq_sum=jnp.zeros((), jnp.float32),
    )


# --------------------------------------------------------------------------------------------
# The maths (paper eqs. 2-4)
# --------------------------------------------------------------------------------------------


def fit(v: jax.Array, r: jax.Array, n_bins: int) -> tuple[jax.Array, jax.Array]:
    """Quantile fit of K pairs (paper eqs. 2-3, the reference program's binning): ``(edges, N)``.

    A stable sort by ``v`` (ties keep arrival order, as in :func:`asrn.scheme.fit`), ``K // B``
    samples per bin with the remainder dropped, ``e_b`` the bin's smallest ``v``, ``S_b`` its
    rewards' population std, ``N_b = sqrt((S_max - S_b)(S_max + S_b))``: the factored form keeps
    ``N_b`` exactly 0 where ``S_b = S_max`` and loses less to float32 cancellation near it.
    Vectorised over leading axes.
    """
    K = v.shape[-1]
    step = K // n_bins
    v_sorted, r_sorted = jax.lax.sort((v, r), dimension=v.ndim - 1, is_stable=True, num_keys=1)
    shape = (*v.shape[:-1], n_bins, step)
    edges = v_sorted[..., : n_bins * step].reshape(shape)[..., 0]
    S = jnp.std(r_sorted[..., : n_bins * step].reshape(shape), axis=-1)
    S_max = jnp.max(S, axis=-1, keepdims=True)
    return edges, jnp.sqrt(jnp.maximum((S_max - S) * (S_max + S), 0.0))


def bin_index(v: jax.Array, edges: jax.Array) -> jax.Array:
    """The bin of each ``v``: the largest ``b`` with ``edges[b] <= v``, 0 below every edge.

    ``edges`` is ``(..., B)`` and broadcasts against ``v[..., None]``; among equal edges ``v``
    lands in the last of them, as in :func:`asrn.scheme.bin_index`.
    """
    return jnp.maximum(jnp.sum(edges <= v[..., None], axis=-1) - 1, 0).astype(jnp.int32)


@custom_vmap
def _fit_if(
    due: jax.Array,
    v_buf: jax.Array,
    r_buf: jax.Array,
    rows: jax.Array,
    v: jax.Array,
    r: jax.Array,
    edges: jax.Array,
    noise: jax.Array,
) -> Any:
    """``fit`` of the buffer with ``(v, r)`` written at ``rows`` (``K``: not written) where ``due``,
    else ``(edges, noise)``; the sort runs only if any instance is due.

    Vectorised over leading axes. Its batching rule hands the mapped axis to this same function,
    so under ``vmap`` (nested too) the one ``lax.cond`` asks whether *any* instance is due instead
    of turning into a select that would sort on every call. The pairs are written inside the
    branch, on a copy made only when a fit runs, so that the caller's buffer is updated in place.
    """
    n_bins = edges.shape[-1]

    def refit() -> tuple[jax.Array, jax.Array]:
        new_edges, new_noise = fit(_write(v_buf, rows, v), _write(r_buf, rows, r), n_bins)
        keep = due[..., None]
        return jnp.where(keep, new_edges, edges), jnp.where(keep, new_noise, noise)

    return jax.lax.cond(jnp.any(due), refit, lambda: (edges, noise))


@_fit_if.def_vmap
def _fit_if_vmap(axis_size: int, in_batched: Any, *args: jax.Array) -> Any:
    spread = [a if b else jnp.broadcast_to(a, (axis_size, *a.shape)) for a, b in zip(args, in_batched, strict=True)]
    return _fit_if(*spread), (True, True)


def _write(buf: jax.Array, rows: jax.Array, values: jax.Array) -> jax.Array:
    """``buf[..., rows] = values`` per leading index; rows out of range are dropped."""
    if buf.ndim == 1:
        return buf.at[rows].set(values, mode="drop")
    flat = jax.vmap(_write)(buf.reshape(-1, buf.shape[-1]), rows.reshape(-1, rows.shape[-1]),
                            values.reshape(-1, values.shape[-1]))
    return flat.reshape(buf.shape)


# --------------------------------------------------------------------------------------------
# The scheme, a batch at a time
# --------------------------------------------------------------------------------------------


class _Positions(NamedTuple):
    cycle: jax.Array
    """i32[n]: 0 for the current cycle, j for the j-th restart within the batch."""
    u: jax.Array
    """i32[n]: the reward's place in its cycle, after the wait (negative: in the wait)."""
    next_u: jax.Array
    """i32: the place of the reward after the batch."""


def _positions(params: SchemeParams, count: jax.Array, n: int) -> _Positions:
    t = count - params.wait + jnp.arange(n, dtype=jnp.int32)
    t_next = count - params.wait + n
    if params.refit == "frozen":
        return _Positions(jnp.zeros(n, jnp.int32), t, t_next)
    P = params.period
    cycle = jnp.where(t >= 0, t // P, 0)
    u = jnp.where(t >= 0, t % P, t)
    return _Positions(cycle, u, jnp.where(t_next >= 0, t_next % P, t_next))


def _phase_codes(params: SchemeParams, u: jax.Array) -> jax.Array:
    K = params.calibration
    return jnp.select([u < 0, u < K, u == K], [WAIT, CALIBRATION, FIT], APPLY).astype(jnp.int32)


def _cycles_per_batch(params: SchemeParams, n: int) -> int:
    """How many cycles a batch of ``n`` rewards can touch (static): 1 when frozen."""
    if params.refit == "frozen":
        return 1
    return (n - 1 + params.period - 1) // params.period + 1


def phases(params: SchemeParams, state: SchemeState, n: int) -> jax.Array:
    """Phase codes (``WAIT``, ``CALIBRATION``, ``FIT``, ``APPLY``) of the next ``n`` rewards.

    What :func:`apply` will do to each: pass unrecorded, record and pass, pass and fit, noise.
    """
    return _phase_codes(params, _positions(params, state.count, n).u)


def _one_fit_per_call(params: SchemeParams, n: int) -> bool:
    """Whether a call of ``n`` rewards holds at most one fit, of the last cycle it touches (static).

    A fit (``u = K``) and a later cycle's first record (``u = P``) are ``P - K`` rewards apart, so
    with ``n <= P - K`` no call holds both: the fit then reads the buffer the call leaves behind.
    """
    return params.refit == "frozen" or n <= params.period - params.calibration


def _record_and_fit(
    params: SchemeParams, state: SchemeState, pos: _Positions, code: jax.Array, v: jax.Array, r: jax.Array
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array, jax.Array]:
    """Record the calibration pairs, fit where a boundary falls: ``(v_buf, r_buf, edges, N_b, N(v))``.

    The buffer ends up holding the last cycle's pairs, written in place (a copy of K floats per
    seed and call would cost more than the rest of a learner's step); ``N(v)`` is each reward's
    noise std by the fit of its own cycle.
    """
    K = params.calibration
    n = v.shape[0]
    recorded = code == CALIBRATION
    last = pos.cycle[-1]
    rows = jnp.where(recorded & (pos.cycle == last), pos.u, K)  # K is out of range: not written
    v_buf, r_buf = _write(state.v_buf, rows, v), _write(state.r_buf, rows, r)
    unwritten = jnp.full(n, K)
    if _one_fit_per_call(params, n):
        due = jnp.any(code == FIT)
        edges, noise_b = _fit_if(due, v_buf, r_buf, unwritten, v, r, state.edges, state.noise)
        if params.refit == "frozen":
            return v_buf, r_buf, edges, noise_b, noise_b[bin_index(v, edges)]
        # An earlier cycle's rewards (before a restart in this call) keep the fit they had.
        mine = (pos.cycle == last)[:, None]
        each_edges = jnp.where(mine, edges, state.edges)
        each_noise = jnp.where(mine, noise_b, state.noise)
        N_v = jnp.take_along_axis(each_noise, bin_index(v, each_edges)[:, None], axis=-1)[:, 0]
        return v_buf, r_buf, edges, noise_b, N_v
    # Calls long against P - K: one fit per cycle touched, each on its own cycle's pairs, written
    # on a copy of the buffer as the call began (rare settings: the copy is the price).
    fits = []
    edges, noise_b = state.edges, state.noise
    for j in range(_cycles_per_batch(params, n)):
        mine = pos.cycle == j
        own = jnp.where(recorded & mine, pos.u, K)
        edges, noise_b = _fit_if(jnp.any(mine & (code == FIT)), state.v_buf, state.r_buf, own, v, r, edges, noise_b)
        fits.append((edges, noise_b))
    all_edges, all_noise = jnp.stack([e for e, _ in fits]), jnp.stack([nb for _, nb in fits])
    each_edges, each_noise = all_edges[pos.cycle], all_noise[pos.cycle]  # (n, B)
    N_v = jnp.take_along_axis(each_noise, bin_index(v, each_edges)[:, None], axis=-1)[:, 0]
    return v_buf, r_buf, all_edges[last], all_noise[last], N_v


@partial(jax.jit, static_argnames=("params",))
def apply(
    params: SchemeParams,
    state: SchemeState,
    v: jax.Array,
    r: jax.Array,
    key: jax.Array,
    noise: NoiseParams,
) -> tuple[SchemeState, jax.Array]:
    """Pass a batch of rewards through the scheme, in order: ``(new state, r_used f32[n])``.

    ``v`` holds the update magnitudes (paper eq. 1: ``|Q_new - Q_old|``, or the TD error of SPEC 4),
    ``r`` the raw rewards, both f32[n]; ``key`` is used whole for the batch's ``n`` draws. Each
    reward gets ``r' = r + sigma z`` with ``z`` standard normal and ``sigma`` the condition's std
    (:class:`NoiseParams`; ``asrn_scale * N_b`` is paper eq. 4). The phases are those of
    :class:`asrn.scheme.ASRN` (SPEC 1): with wait ``W`` exactly ``W + K + 1`` rewards of the first
    cycle pass without ASRN's noise.
    """
    v = jax.lax.stop_gradient(jnp.asarray(v, jnp.float32))
    r = jax.lax.stop_gradient(jnp.asarray(r, jnp.float32))
    if v.ndim != 1 or v.shape != r.shape:
        raise ValueError(f"v and r must be 1-D arrays of one length, got shapes {v.shape} and {r.shape}")
    state = jax.tree.map(jax.lax.stop_gradient, state)
    n, K = v.shape[0], params.calibration
    if n == 0:  # an empty batch (a vectorised env with no transition this step) changes nothing
        return state, r
    pos = _positions(params, state.count, n)
    code = _phase_codes(params, pos.u)
    v_buf, r_buf, edges, noise_b, N_v = _record_and_fit(params, state, pos, code, v, r)
    in_apply = code == APPLY
    scale, uniform, always = (jnp.asarray(x, jnp.float32) for x in noise)
    sigma = jnp.where(in_apply, scale * N_v + uniform, 0.0) + always
    r_used = r + sigma * jax.random.normal(key, (n,), jnp.float32)
    bad = ~(jnp.isfinite(v) & jnp.isfinite(r) & (v >= 0))
    r_used = jnp.where(bad, jnp.nan, r_used)
    noised = in_apply | (always > 0)
    if params.refit == "frozen":
        count = jnp.minimum(state.count, _INT32_MAX - n) + n
    else:
        count = params.wait + pos.next_u
    new_state = SchemeState(
        v_buf=v_buf,
        r_buf=r_buf,
        count=count.astype(jnp.int32),
        edges=edges,
        noise=noise_b,
        fitted=pos.next_u > K,
        n_noised=state.n_noised + jnp.sum(noised, dtype=jnp.int32),
        noise_sq_sum=state.noise_sq_sum + jnp.sum(jnp.where(noised, sigma * sigma, 0.0)),
    )
    return new_state, r_used


def rms(state: SchemeState) -> jax.Array:
    """RMS of the noise std over the rewards noised so far, per state (NaN before any).

    At asrn's amount 1 it is :attr:`asrn.scheme.ASRN.noise_rms`: the sigma of uniform-matched.
    """
    n = state.n_noised
    return jnp.where(n > 0, jnp.sqrt(state.noise_sq_sum / jnp.maximum(n, 1)), jnp.nan)


def pooled_rms(state: SchemeState) -> jax.Array:
    """The RMS over every state of a batch (all leading axes): ``sqrt(sum sq / sum n)`` (SPEC 7)."""
    n = jnp.sum(state.n_noised.astype(jnp.float32))
    return jnp.where(n > 0, jnp.sqrt(jnp.sum(state.noise_sq_sum) / jnp.maximum(n, 1)), jnp.nan)


__all__ = [
    "APPLY",
    "CALIBRATION",
    "CONDITIONS",
    "FIT",
    "PAPER_UNIFORM_SIGMA",
    "REFITS",
    "WAIT",
    "NoiseParams",
    "SchemeParams",
    "SchemeState",
    "apply",
    "bin_index",
    "fit",
    "init",
    "noise_params",
    "phases",
    "pooled_rms",
    "rms",
    "stack_noise_params",
]
