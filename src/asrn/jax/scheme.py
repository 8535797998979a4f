"""ASRN as pure JAX: immutable state, pure functions, an explicit key.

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
  with ``N_b`` read in reverse bin order for ``inverted`` and only on the samples the caller marks
  for ``marked_only``; so none, asrn, uniform-matched, the paper's uniform, every dose ``c`` of
  the dose-response study and the allocation controls share one compiled program.

The fit (a sort of the ``K`` pairs) runs only in the call that reaches the boundary, also under
``vmap``: a plain ``lax.cond`` on a per-seed predicate would run the sort on every call there.
Seeds in lockstep reach the boundary in the same call, so one sort per boundary serves them all.

Numbers. Floats are float32. Edges are the recorded ``v`` themselves, so bins and
phases equal the float64 reference's on a float32 stream; ``S_b``, ``N_b`` and the noise RMS agree
with it to float32 rounding over float32's whole normal range (``1.2e-38`` to ``3.4e38``): the
statistics are computed on values scaled by a power of two where their squares would leave that
range, so rewards of ``1e20`` or ``1e-30`` fit as the reference fits them. The noise variances are
summed in a fixed order with a compensated, exponent-scaled accumulator, so a run's
:func:`noise_var_sum` does not depend on how many runs are ``vmap``-ped beside it, and the counters
cannot wrap (the noised count is two int32 words, read on the host with :func:`noised_count`).
Numpy inputs beyond float32's range (finite magnitudes above ``3.4e38`` or below ``1.2e-38``, zero
aside) are refused by name, as are conditions whose sigmas float32 cannot hold.

Refused rewards. Nothing can raise inside ``jit``. A reward with a non-finite ``v`` or ``r``, or a
negative ``v``, is refused as :class:`asrn.scheme.ASRN` refuses it (a ``ValueError`` there, its
state unchanged): its ``r_used`` is NaN, so the learner's loss shows it at once, and the scheme goes
on as if it had not arrived: it is not recorded, takes no place in the phases and is not counted as
noised. So one NaN reward during calibration makes that reward's ``r_used`` NaN and nothing else:
the fit is the reference's on the other rewards. A noised reward whose value overflows float32 is
refused the same way (after it took its place in the phases). ``state.n_refused`` counts both.
The scheme is not differentiable (its outputs are targets): inputs go through ``stop_gradient``.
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
CONDITIONS = ("none", "asrn", "uniform-matched", "uniform", "inverted", "oracle-boring")
PAPER_UNIFORM_SIGMA = 0.1
"""The paper's "reward noising, sigma = 0.1" baseline."""

WAIT, CALIBRATION, FIT, APPLY = 0, 1, 2, 3
"""Phase codes of a reward (:func:`phases`); ``FIT`` is the reward at the calibration boundary."""
_REFUSED = -1
"""The phase code of a refused reward inside :func:`apply` (it takes no place in the phases)."""

_F32_MAX = float(np.finfo(np.float32).max)
_F32_TINY = float(np.finfo(np.float32).tiny)
_MAX_BATCH = 2**29
"""The most rewards one call takes: the int32 counters keep room for a batch."""
_COUNT_CAP = 2**30
"""With ``refit="frozen"`` the phase counter stops here (+ one batch): only ``count > wait + K`` matters."""
_LIMB = 2**30
"""The noised count is ``noised_hi * 2**30 + noised_lo``: 2**61 rewards before it could wrap."""
_SAFE_EXP = 48
"""Values whose binary exponent is within +-48 are used as they are (their squares, summed over up
to 2**30 samples, stay inside float32); beyond, a fit scales them by a power of two."""
_SUM_HEADROOM = 32
"""The noise-variance accumulator scales each sigma to at most 2**32: squares <= 2**64, sums <= 2**125."""
_EXP_START = -160
"""The accumulator's scale before any noise: below every float32 normal number's exponent - 32."""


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


class _StateFields(NamedTuple):
    v_buf: jax.Array
    """f32[K]: the current calibration's update magnitudes, in arrival order."""
    r_buf: jax.Array
    """f32[K]: their raw rewards."""
    count: jax.Array
    """i32: rewards seen in the current cycle, the wait included (a restarted cycle begins at
    ``wait``, as the wait happens once); refused rewards are not counted. With ``refit="frozen"``
    it stops growing past 2**30 (only whether it is past ``wait + K`` matters then)."""
    edges: jax.Array
    """f32[B]: the last fit's lower bin edges ``e_b`` (zeros before the first fit)."""
    noise: jax.Array
    """f32[B]: the last fit's ``N_b = sqrt(S_max^2 - S_b^2)`` (paper eq. 3)."""
    fitted: jax.Array
    """bool: the current cycle is in its apply phase (the fit above is the one in use)."""
    noised_lo: jax.Array
    """i32: rewards noised so far, modulo 2**30 (:func:`noised_count` gives the count)."""
    noised_hi: jax.Array
    """i32: rewards noised so far, in units of 2**30."""
    sq_sum: jax.Array
    """f32: the sum of the noise variances added, divided by ``4 ** sq_exp`` (:func:`noise_var_sum`)."""
    sq_err: jax.Array
    """f32: the rounding error of ``sq_sum`` (compensated summation), on the same scale."""
    sq_exp: jax.Array
    """i32: the scale of the two above (the sums are of ``(sigma / 2**sq_exp)^2``)."""
    n_refused: jax.Array
    """i32: rewards refused so far (non-finite ``v`` or ``r``, negative ``v``, or a noised value
    beyond float32); it stops growing past 2**30."""


class SchemeState(_StateFields):
    """One scheme's state: arrays only, so that ``vmap`` maps it and a ``lax.scan`` carries it.

    Two statistics are read on the host (outside ``jit``), exactly: :attr:`n_noised` (int64) and
    :attr:`noise_sq_sum` (float64); inside a traced function use :func:`rms`. ``_replace`` also
    takes those two names, to set the statistics directly.
    """

    __slots__ = ()

    @property
    def n_noised(self) -> np.ndarray:
        """Rewards noised so far (int64, on the host): :func:`noised_count`."""
        return noised_count(self)

    @property
    def noise_sq_sum(self) -> np.ndarray:
        """The sum of the noise variances added to them (float64, on the host): :func:`noise_var_sum`."""
        return noise_var_sum(self)

    def _replace(self, **kwargs: Any) -> SchemeState:
        if "n_noised" in kwargs:
            n = jnp.asarray(kwargs.pop("n_noised"), jnp.int32)
            kwargs.update(noised_lo=n % _LIMB, noised_hi=n // _LIMB)
        if "noise_sq_sum" in kwargs:
            total = jnp.asarray(kwargs.pop("noise_sq_sum"), jnp.float32)
            kwargs.update(sq_sum=total, sq_err=jnp.zeros_like(total), sq_exp=jnp.zeros(jnp.shape(total), jnp.int32))
        return super()._replace(**kwargs)


def _host(x: Any, name: str) -> np.ndarray:
    if isinstance(x, jax.core.Tracer):
        raise TypeError(f"SchemeState.{name} is read on the host, outside jit; inside a traced function use rms(state)")
    return np.asarray(x)


def noised_count(state: SchemeState) -> np.ndarray:
    """Rewards noised so far, per state (int64, on the host; exact)."""
    hi = _host(state.noised_hi, "n_noised").astype(np.int64)
    return hi * _LIMB + _host(state.noised_lo, "n_noised").astype(np.int64)


def noise_var_sum(state: SchemeState) -> np.ndarray:
    """The sum of the noise variances added so far, per state (float64, on the host).

    Summed in arrival order within a call's fixed tree and compensated across calls, so it is
    the same for a run alone or among any number of ``vmap``-ped runs, and within float32 rounding
    of the exact sum (the reference's ``noise_var_sum``) at any sigma float32 holds.
    """
    total = _host(state.sq_sum, "noise_sq_sum").astype(np.float64) + _host(state.sq_err, "noise_sq_sum")
    return np.ldexp(total, 2 * _host(state.sq_exp, "noise_sq_sum").astype(np.int32))


class _NoiseFields(NamedTuple):
    asrn_scale: Any
    """The factor on ASRN's ``N_b``: 1 for asrn, ``c`` for a dose ``c``."""
    uniform_sigma: Any
    """One sigma for every apply-phase reward: the uniform-matched control."""
    always_sigma: Any
    """One sigma for every reward, the scheme's phases ignored: the paper's uniform baseline."""
    inverted: Any
    """1: ASRN's per-bin noise reversed, bin ``b`` gets ``N_{B-1-b}`` (most noise where ``|TD|`` is
    large); 0: ``N_b``."""
    marked_only: Any
    """1: noise only on the samples the caller marks (:func:`apply`'s ``marked``); the others pass
    unchanged and are not counted as noised. 0: the marks are ignored."""


class NoiseParams(_NoiseFields):
    """A condition as numbers: the noise std of a reward is
    ``asrn_scale * N(v) + uniform_sigma`` in the apply phase, plus ``always_sigma`` on every
    reward from the first, where ``N(v)`` is ``N_b`` of the bin of ``v`` (``N_{B-1-b}`` if
    ``inverted``), and the std is 0 on samples the caller did not mark if ``marked_only``.
    Leaves are f32 scalars, or f32[N] to ``vmap`` over conditions. ``inverted`` and
    ``marked_only`` may be left out: they are then 0, in the shape of ``asrn_scale``.
    """

    __slots__ = ()

    def __new__(
        cls, asrn_scale: Any, uniform_sigma: Any, always_sigma: Any, inverted: Any = None, marked_only: Any = None
    ) -> NoiseParams:
        if inverted is None or marked_only is None:
            if isinstance(asrn_scale, jax.Array):
                off: Any = jnp.zeros(jnp.shape(asrn_scale), jnp.float32)
            else:
                off = np.zeros(np.shape(asrn_scale), np.float32)[()]
            inverted = off if inverted is None else inverted
            marked_only = off if marked_only is None else marked_only
        return super().__new__(cls, asrn_scale, uniform_sigma, always_sigma, inverted, marked_only)


def _float32_value(name: str, value: float) -> np.float32:
    """``value`` as float32, refused by name if float32 cannot hold it."""
    if value != 0.0 and not _F32_TINY <= abs(value) <= _F32_MAX:
        raise ValueError(
            f"{name} = {value:.6g} does not fit float32 (magnitudes {_F32_TINY:.3g} to {_F32_MAX:.3g}, or 0), "
            "the JAX scheme's precision"
        )
    return np.float32(value)


def noise_params(condition: str, amount: float = 1.0, sigma_matched: float = math.nan) -> NoiseParams:
    """The numbers of a condition at a dose ``amount``.

    - ``none``: no noise;
    - ``asrn``: ASRN's ``N_b`` times ``amount``;
    - ``uniform-matched``: ``amount * sigma_matched`` on every apply-phase reward, with
      ``sigma_matched`` the RMS noise ASRN added at amount 1 (:func:`pooled_rms`), so that at each
      amount asrn and uniform-matched add the same average noise and only its allocation differs;
    - ``uniform``: the paper's 0.1 times ``amount`` on every reward;
    - ``inverted``: ASRN's per-bin noise in reverse bin order (bin ``b`` gets ``N_{B-1-b}``) times
      ``amount``: to match asrn's RMS, scale ``amount`` by asrn's RMS over inverted's at 1;
    - ``oracle-boring``: ``amount * sigma_matched`` on the apply-phase rewards the caller marks
      (:func:`apply`'s ``marked``, e.g. the boring choice's transitions), none elsewhere; the
      caller picks ``sigma_matched`` (asrn's RMS for the same RMS per noised reward, or that times
      ``sqrt(noised / marked)`` for the same total noise).
    """
    check_choice("condition", condition, CONDITIONS)
    amount = check_real("amount", amount, low=0.0)
    scale = uniform = always = inverted = marked_only = 0.0
    if condition in ("asrn", "inverted"):
        scale = amount
        inverted = float(condition == "inverted")
    elif condition in ("uniform-matched", "oracle-boring"):
        if isinstance(sigma_matched, (int, float)) and math.isnan(sigma_matched):
            raise ValueError(f"condition {condition!r} needs sigma_matched (the RMS noise ASRN added)")
        uniform = amount * check_real("sigma_matched", sigma_matched, low=0.0)
        marked_only = float(condition == "oracle-boring")
    elif condition == "uniform":
        always = amount * PAPER_UNIFORM_SIGMA
    what = {"asrn_scale": scale, "uniform_sigma": uniform, "always_sigma": always}
    values = [_float32_value(f"{name} (amount {amount:g})", x) for name, x in what.items()]
    return NoiseParams(*values, np.float32(inverted), np.float32(marked_only))


def stack_noise_params(conditions: Any) -> NoiseParams:
    """Several :class:`NoiseParams` as one with leaves f32[N], the axis ``vmap`` maps over."""
    conditions = [NoiseParams(*c) for c in conditions]
    if not conditions:
        raise ValueError("stack_noise_params needs at least one NoiseParams")
    return NoiseParams(*(np.asarray(leaf, dtype=np.float32) for leaf in zip(*conditions, strict=True)))


def init(params: SchemeParams) -> SchemeState:
    """The state before the first reward: empty buffer, no fit, counters at zero."""
    K, B = params.calibration, params.n_bins
    zero = jnp.zeros((), jnp.int32)
    return SchemeState(
        v_buf=jnp.zeros(K, jnp.float32),
        r_buf=jnp.zeros(K, jnp.float32),
        count=zero,
        edges=jnp.zeros(B, jnp.float32),
        noise=jnp.zeros(B, jnp.float32),
        fitted=jnp.zeros((), bool),
        noised_lo=zero,
        noised_hi=zero,
        sq_sum=jnp.zeros((), jnp.float32),
        sq_err=jnp.zeros((), jnp.float32),
        sq_exp=jnp.full((), _EXP_START, jnp.int32),
        n_refused=zero,
    )


# --------------------------------------------------------------------------------------------
# The maths (paper eqs. 2-4)
# --------------------------------------------------------------------------------------------


def _shift(m: jax.Array) -> jax.Array:
    """The power of two to scale values of magnitude up to ``m`` by: 0 for ordinary magnitudes
    (exponent within +-48, the numbers then exactly those of the unscaled formula), else ``m``'s."""
    _, e = jnp.frexp(m)
    return jnp.where(jnp.abs(e) > _SAFE_EXP, e, 0).astype(jnp.int32)


def _scaled(x: jax.Array, k: jax.Array) -> jax.Array:
    return jnp.where(k == 0, x, jnp.ldexp(x, -k))


def _unscaled(x: jax.Array, k: jax.Array) -> jax.Array:
    return jnp.where(k == 0, x, jnp.ldexp(x, k))


def _std(x: jax.Array) -> jax.Array:
    """Population std over the last axis, over float32's whole range: values whose squares would
    overflow (or underflow) are scaled by a power of two first, exactly."""
    k = _shift(jnp.max(jnp.abs(x), axis=-1))
    return _unscaled(jnp.std(_scaled(x, k[..., None]), axis=-1), k)


def _noise_from_std(S: jax.Array) -> jax.Array:
    """``N_b = sqrt((S_max - S_b)(S_max + S_b))``, the factored form (exactly 0 where ``S_b = S_max``,
    less float32 cancellation near it), scaled like :func:`_std` where the product would overflow."""
    S_max = jnp.max(S, axis=-1, keepdims=True)
    k = _shift(S_max)
    Ss, Ms = _scaled(S, k), _scaled(S_max, k)
    return _unscaled(jnp.sqrt(jnp.maximum((Ms - Ss) * (Ms + Ss), 0.0)), k)


def fit(v: jax.Array, r: jax.Array, n_bins: int) -> tuple[jax.Array, jax.Array]:
    """Quantile fit of K pairs (paper eqs. 2-3, the reference program's binning): ``(edges, N)``.

    A stable sort by ``v`` (ties keep arrival order, as in :func:`asrn.scheme.fit`), ``K // B``
    samples per bin with the remainder dropped, ``e_b`` the bin's smallest ``v``, ``S_b`` its
    rewards' population std, ``N_b = sqrt((S_max - S_b)(S_max + S_b))``, both computed so that
    any finite float32 rewards fit (see the module's notes). Vectorised over leading axes.
    """
    K = v.shape[-1]
    step = K // n_bins
    v_sorted, r_sorted = jax.lax.sort((v, r), dimension=v.ndim - 1, is_stable=True, num_keys=1)
    shape = (*v.shape[:-1], n_bins, step)
    edges = v_sorted[..., : n_bins * step].reshape(shape)[..., 0]
    S = _std(r_sorted[..., : n_bins * step].reshape(shape))
    return edges, _noise_from_std(S)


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
    flat = jax.vmap(_write)(
        buf.reshape(-1, buf.shape[-1]), rows.reshape(-1, rows.shape[-1]), values.reshape(-1, values.shape[-1])
    )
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
    last: jax.Array
    """i32: the cycle of the batch's last reward that is not refused (0 if none is)."""


def _positions(params: SchemeParams, count: jax.Array, before: jax.Array, taken: jax.Array) -> _Positions:
    """Places of a batch's rewards: ``before[i]`` rewards of the batch precede reward ``i`` in the
    stream (the refused ones take no place), ``taken`` rewards of it take a place in all."""
    t = count - params.wait + before
    t_next = count - params.wait + taken
    n = before.shape[0]
    if params.refit == "frozen":
        return _Positions(jnp.zeros(n, jnp.int32), t, t_next, jnp.zeros((), jnp.int32))
    P = params.period
    cycle = jnp.where(t >= 0, t // P, 0)
    u = jnp.where(t >= 0, t % P, t)
    last = jnp.where(t_next - 1 >= 0, (t_next - 1) // P, 0)
    return _Positions(jnp.minimum(cycle, last), u, jnp.where(t_next >= 0, t_next % P, t_next), last)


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

    What :func:`apply` will do to each, if none is refused: pass unrecorded, record and pass,
    pass and fit, noise.
    """
    return _phase_codes(params, _positions(params, state.count, jnp.arange(n, dtype=jnp.int32), n).u)


def _one_fit_per_call(params: SchemeParams, n: int) -> bool:
    """Whether a call of ``n`` rewards holds at most one fit, of the last cycle it touches (static).

    A fit (``u = K``) and a later cycle's first record (``u = P``) are ``P - K`` rewards apart, so
    with ``n <= P - K`` no call holds both: the fit then reads the buffer the call leaves behind.
    """
    return params.refit == "frozen" or n <= params.period - params.calibration


def _record_and_fit(
    params: SchemeParams, state: SchemeState, pos: _Positions, code: jax.Array, v: jax.Array, r: jax.Array
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array, jax.Array, jax.Array]:
    """Record the calibration pairs, fit where a boundary falls:
    ``(v_buf, r_buf, edges, N_b, edges of each reward, N_b of each reward)``.

    The buffer ends up holding the last cycle's pairs, written in place (a copy of K floats per
    seed and call would cost more than the rest of a learner's step); the last two are each
    reward's fit, that of its own cycle: f32[B] when one fit serves the whole call, else f32[n, B].
    """
    K = params.calibration
    n = v.shape[0]
    recorded = code == CALIBRATION
    last = pos.last
    rows = jnp.where(recorded & (pos.cycle == last), pos.u, K)  # K is out of range: not written
    v_buf, r_buf = _write(state.v_buf, rows, v), _write(state.r_buf, rows, r)
    unwritten = jnp.full(n, K)
    if _one_fit_per_call(params, n):
        due = jnp.any(code == FIT)
        edges, noise_b = _fit_if(due, v_buf, r_buf, unwritten, v, r, state.edges, state.noise)
        if params.refit == "frozen":
            return v_buf, r_buf, edges, noise_b, edges, noise_b
        # An earlier cycle's rewards (before a restart in this call) keep the fit they had.
        mine = (pos.cycle == last)[:, None]
        each_edges = jnp.where(mine, edges, state.edges)
        each_noise = jnp.where(mine, noise_b, state.noise)
        return v_buf, r_buf, edges, noise_b, each_edges, each_noise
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
    return v_buf, r_buf, all_edges[last], all_noise[last], all_edges[pos.cycle], all_noise[pos.cycle]


def _tree_sum(x: jax.Array) -> jax.Array:
    """The sum of f32[n] by a fixed tree of pairwise adds (zeros padded to a power of two): the
    same order, hence the same bits, whatever ``vmap`` or the compiler does around it."""
    n = x.shape[0]
    size = 1 << max(n - 1, 0).bit_length()
    if size > n:
        x = jnp.concatenate([x, jnp.zeros(size - n, x.dtype)])
    while x.shape[0] > 1:
        half = x.shape[0] // 2
        x = x[:half] + x[half:]
    return x[0]


def _two_sum(a: jax.Array, b: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``a + b`` and its rounding error, exactly (Knuth's TwoSum: additions only)."""
    s = a + b
    b_part = s - a
    a_part = s - b_part
    return s, (a - a_part) + (b - b_part)


def _add_noise_variances(state: SchemeState, sigma: jax.Array, counted: jax.Array) -> tuple[jax.Array, ...]:
    """``(sq_sum, sq_err, sq_exp)`` after adding ``sigma^2`` of the counted rewards.

    The sigmas are scaled by ``2**-sq_exp`` (a power of two: exact), with ``sq_exp`` raised when a
    larger sigma arrives (the sums so far rescaled, exactly but for terms below float32's range,
    which are then below its rounding too); the squares are materialised before they are added,
    so that no compiler fuses a square into an add (a fused multiply-add rounds once, not twice,
    and whether it is used can depend on the batch shape).
    """
    live = counted & (sigma > 0)
    _, e = jnp.frexp(jnp.where(live, sigma, 0.0))
    e_max = jnp.max(jnp.where(live, e, _EXP_START + _SUM_HEADROOM))
    exp = jnp.maximum(state.sq_exp, e_max - _SUM_HEADROOM)
    drop = 2 * (state.sq_exp - exp)
    hi, lo = jnp.ldexp(state.sq_sum, drop), jnp.ldexp(state.sq_err, drop)
    s = jnp.where(live, jnp.ldexp(sigma, -exp), 0.0)
    squares = jax.lax.optimization_barrier(s * s)
    # The error carried so far goes into the next addition: it stays below an ulp of the sum, and
    # the sum's error below float32 rounding of the whole (not of each call's term times the calls).
    return (*_two_sum(hi, _tree_sum(squares) + lo), exp)


def _check_host_values(name: str, x: Any) -> None:
    """Refuse numpy (or Python) numbers that float32 cannot hold: finite magnitudes above its max
    or below its smallest normal number (zero aside). NaN and infinity are refused rewards."""
    if isinstance(x, jax.Array):
        return  # float32 already (or a tracer: nothing to check before the run)
    arr = np.asarray(x)
    if arr.dtype.kind not in "fiu" or arr.dtype == np.float32 or arr.size == 0:
        return
    a = np.abs(arr[np.isfinite(arr)].astype(np.float64))
    bad = a[(a > _F32_MAX) | ((a > 0) & (a < _F32_TINY))]
    if bad.size:
        raise ValueError(
            f"{name}: {bad[0]:.6g} does not fit float32 (magnitudes {_F32_TINY:.3g} to {_F32_MAX:.3g}, or 0), "
            "the JAX scheme's precision"
        )


def apply(
    params: SchemeParams,
    state: SchemeState,
    v: Any,
    r: Any,
    key: jax.Array,
    noise: NoiseParams,
    marked: Any = None,
) -> tuple[SchemeState, jax.Array]:
    """Pass a batch of rewards through the scheme, in order: ``(new state, r_used f32[n])``.

    ``v`` holds the update magnitudes (paper eq. 1: ``|Q_new - Q_old|``, or a deep learner's TD error),
    ``r`` the raw rewards, both f32[n]; ``key`` is used whole for the batch's ``n`` draws. Each
    reward gets ``r' = r + sigma z`` with ``z`` standard normal and ``sigma`` the condition's std
    (:class:`NoiseParams`; ``asrn_scale * N_b`` is paper eq. 4). The phases are those of
    :class:`asrn.scheme.ASRN`: with wait ``W`` exactly ``W + K + 1`` rewards of the first
    cycle pass without ASRN's noise. ``marked`` (bool[n], optional) marks the samples a
    ``marked_only`` condition may noise (``oracle-boring``: the boring choice's transitions); without
    it none is marked; other conditions ignore it. Refused rewards: see the module's notes.
    """
    _check_host_values("v (update magnitudes)", v)
    _check_host_values("r (rewards)", r)
    if not isinstance(noise, NoiseParams):
        noise = NoiseParams(*noise)
    return _apply(params, state, v, r, key, noise, marked)


@partial(jax.jit, static_argnames=("params",))
def _apply(
    params: SchemeParams,
    state: SchemeState,
    v: Any,
    r: Any,
    key: jax.Array,
    noise: NoiseParams,
    marked: Any,
) -> tuple[SchemeState, jax.Array]:
    v = jax.lax.stop_gradient(jnp.asarray(v, jnp.float32))
    r = jax.lax.stop_gradient(jnp.asarray(r, jnp.float32))
    if v.ndim != 1 or v.shape != r.shape:
        raise ValueError(f"v and r must be 1-D arrays of one length, got shapes {v.shape} and {r.shape}")
    n, K, B = v.shape[0], params.calibration, params.n_bins
    if marked is None:
        marked = jnp.zeros(n, bool)
    marked = jax.lax.stop_gradient(jnp.asarray(marked))
    if marked.shape != v.shape or marked.dtype != bool:
        got = f"{marked.dtype} {marked.shape}"
        raise ValueError(f"marked must be a bool array of the batch's shape {v.shape}, got {got}")
    if n > _MAX_BATCH:
        raise ValueError(f"a batch holds at most 2**29 rewards (int32 counters), got {n}")
    state = SchemeState(*jax.tree.map(jax.lax.stop_gradient, tuple(state)))
    if n == 0:  # an empty batch (a vectorised env with no transition this step) changes nothing
        return state, r
    valid = jnp.isfinite(v) & jnp.isfinite(r) & (v >= 0)
    takes = valid.astype(jnp.int32)
    taken = jnp.sum(takes)
    # Frozen, every count past wait + K is the same: held at 2**30, the places below cannot overflow.
    count = jnp.minimum(state.count, _COUNT_CAP) if params.refit == "frozen" else state.count
    pos = _positions(params, count, jnp.cumsum(takes) - takes, taken)
    code = jnp.where(valid, _phase_codes(params, pos.u), _REFUSED)
    v_buf, r_buf, edges, noise_b, each_edges, each_noise = _record_and_fit(params, state, pos, code, v, r)
    scale, uniform, always, inverted, marked_only = (jnp.asarray(x, jnp.float32) for x in noise)
    b = bin_index(v, each_edges)
    b = jnp.where(inverted > 0, B - 1 - b, b)
    N_v = each_noise[b] if each_noise.ndim == 1 else jnp.take_along_axis(each_noise, b[:, None], axis=-1)[:, 0]
    in_apply = code == APPLY
    sigma = jnp.where(in_apply, scale * N_v + uniform, 0.0) + always
    open_ = valid & (marked | ~(marked_only > 0))  # the samples this condition may noise
    sigma = jnp.where(open_, sigma, 0.0)
    r_used = r + sigma * jax.random.normal(key, (n,), jnp.float32)
    ok = valid & jnp.isfinite(r_used)
    r_used = jnp.where(ok, r_used, jnp.nan)
    counted = open_ & ok & (in_apply | (always > 0))
    count = count + taken if params.refit == "frozen" else params.wait + pos.next_u
    lo = state.noised_lo + jnp.sum(counted, dtype=jnp.int32)
    sq_sum, sq_err, sq_exp = _add_noise_variances(state, sigma, counted)
    new_state = SchemeState(
        v_buf=v_buf,
        r_buf=r_buf,
        count=count.astype(jnp.int32),
        edges=edges,
        noise=noise_b,
        fitted=pos.next_u > K,
        noised_lo=lo % _LIMB,
        noised_hi=state.noised_hi + lo // _LIMB,
        sq_sum=sq_sum,
        sq_err=sq_err,
        sq_exp=sq_exp,
        n_refused=jnp.minimum(state.n_refused, _COUNT_CAP) + jnp.sum(~ok, dtype=jnp.int32),
    )
    return new_state, r_used


def _noised_f32(state: SchemeState) -> jax.Array:
    return state.noised_hi.astype(jnp.float32) * float(_LIMB) + state.noised_lo.astype(jnp.float32)


def rms(state: SchemeState) -> jax.Array:
    """RMS of the noise std over the rewards noised so far, per state (NaN before any).

    At asrn's amount 1 it is :attr:`asrn.scheme.ASRN.noise_rms`: the sigma of uniform-matched.
    Traceable (float32); on the host, ``sqrt(noise_var_sum / noised_count)`` in float64 is the same.
    """
    n = _noised_f32(state)
    mean = (state.sq_sum + state.sq_err) / jnp.maximum(n, 1.0)
    return jnp.where(n > 0, jnp.ldexp(jnp.sqrt(mean), state.sq_exp), jnp.nan)


def pooled_rms(state: SchemeState) -> jax.Array:
    """The RMS over every state of a batch (all leading axes): ``sqrt(sum sq / sum n)``."""
    n = jnp.sum(_noised_f32(state))
    top = jnp.max(state.sq_exp)
    total = jnp.sum(jnp.ldexp(state.sq_sum + state.sq_err, 2 * (state.sq_exp - top)))
    return jnp.where(n > 0, jnp.ldexp(jnp.sqrt(total / jnp.maximum(n, 1.0)), top), jnp.nan)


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
    "noise_var_sum",
    "noised_count",
    "phases",
    "pooled_rms",
    "rms",
    "stack_noise_params",
]
