"""Adaptive Symmetric Reward Noising: the scheme itself, independent of any learner.

A learner tells ASRN, for every reward ``r_t`` it learns from, how far that reward moved its
estimate: the update magnitude ``v_t = |Q_new - Q_old| = |alpha * delta_t|`` (paper eq. 1), with
``delta_t`` computed from the raw reward. ASRN uses ``v_t`` as a proxy for how noisy the area of
the environment is, in four phases counted in rewards seen:

1. *wait* (``wait`` rewards, default 0): rewards pass unchanged and nothing is recorded;
2. *calibration* (``calibration`` = K rewards): the pairs ``(v_t, r_t)`` are recorded, rewards
   pass unchanged;
3. *fit*, once, at the reward that follows the K calibration rewards (paper eqs. 2-3): the K
   pairs are split into ``n_bins`` bins by ``v``; bin ``b`` gets the population standard deviation
   ``S_b`` of its rewards, and the noise ``N_b = sqrt(S_max^2 - S_b^2)``. That reward, as in the
   reference program, is neither recorded nor noised: it passes unchanged;
4. *apply* (paper eq. 4): every later reward becomes ``r'_t ~ Normal(r_t, N_b^2)``, ``b`` the bin
   of ``v_t``. So exactly ``wait + K + 1`` rewards pass unchanged before the first noised one.

The noise has mean zero, so mean rewards are unchanged, and after it every bin's reward variance
is ``S_b^2 + N_b^2 = S_max^2``: boring (low-variance) areas look as noisy as interesting ones.

The pure functions :func:`fit`, :func:`bin_index`, :func:`noise_std` and :func:`noised_rewards`
are vectorised over leading axes (one fit per agent, say); :class:`ASRN` is the stateful wrapper
one learner owns. :class:`UniformNoise` is the paper's non-adaptive baseline.

Semantics of the authors' reference program (the one that made the published figures), which are
the defaults here:

- ``binning="quantile"``: sort the samples by ``v`` (stably, so ties keep arrival order), take
  ``step = K // n_bins`` samples per bin and drop the remainder; a bin's edge is its smallest ``v``;
- the bin of ``v`` is the largest ``b`` with ``edge_b <= v``, bin 0 below every edge; with many
  equal ``v`` (a deterministic arm gives ``v = 0`` over and over) several edges coincide and ``v``
  lands in the *last* of them;
- ``S_b`` uses ``ddof = 0``.

The literal reading of the paper's "N equally-sized bins" is ``binning="uniform"``: equal-width
bins over ``[min v, max v]`` of the calibration samples, with the same bin rule. An empty bin
has ``S_b = 0`` (no evidence of reward variance there), so it receives the full noise ``S_max``.
"""

from __future__ import annotations

import numbers
import os
import warnings
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from asrn._io import read_json, write_json_atomic
from asrn._validate import check_choice, check_finite_array, check_int, check_memory, check_real

BINNINGS = ("quantile", "uniform")
REFITS = ("frozen", "window", "periodic")
STATE_FORMAT = "asrn-state"
STATE_VERSION = 2
"""Version 2 adds the noise statistics (``noised``, ``noise_var_sum``); version 1 states still load."""


# --------------------------------------------------------------------------------------------
# Pure maths
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ASRNFit:
    """The fitted state of ASRN: bin edges, per-bin reward std and per-bin noise std.

    Arrays have shape ``(..., n_bins)``; leading axes index independent fits (agents).
    """

    edges: np.ndarray
    """Lower edge ``e_b`` of each bin, ascending along the last axis."""
    S: np.ndarray
    """``S_b``: population standard deviation of the calibration rewards in bin ``b``."""
    N: np.ndarray
    """``N_b = sqrt(S_max^2 - S_b^2)``: the noise standard deviation added in bin ``b``."""

    @property
    def n_bins(self) -> int:
        return int(self.edges.shape[-1])

    @property
    def S_max(self) -> np.ndarray:
        """``max_b S_b`` (per leading index)."""
        return self.S.max(axis=-1)

    def bin_index(self, v: Any) -> np.ndarray:
        """Bin of each update magnitude ``v`` (see :func:`bin_index`)."""
        return bin_index(v, self.edges)

    def noise_std(self, v: Any) -> np.ndarray:
        """``N_b`` for the bin of each ``v`` (see :func:`noise_std`)."""
        return noise_std(v, self)

    def to_dict(self) -> dict[str, Any]:
        return {"edges": self.edges.tolist(), "S": self.S.tolist(), "N": self.N.tolist()}

    @classmethod
    def from_dict(cls, data: dict[str, Any], ndim: int | None = 1) -> ASRNFit:
        """The fit from :meth:`to_dict`'s plain data, checked field by field (``ValueError`` naming
        the field): finite, ``S`` and ``N`` >= 0, edges ascending, ``ndim`` axes (1: one learner's
        fit; ``None``: any number of leading axes)."""
        if not isinstance(data, dict):
            raise ValueError(f"fit must be a mapping with 'edges', 'S' and 'N', got {type(data).__name__}")
        arrays = {}
        for key in ("edges", "S", "N"):
            if key not in data:
                raise ValueError(f"fit.{key}: missing")
            try:
                arrays[key] = check_finite_array(f"fit.{key}", data[key])
            except (TypeError, ValueError) as err:
                raise ValueError(
                    str(err) if str(err).startswith("fit.") else f"fit.{key}: not an array of numbers"
                ) from None
        edges, S, N = arrays["edges"], arrays["S"], arrays["N"]
        if not (edges.shape == S.shape == N.shape) or edges.ndim == 0 or edges.shape[-1] == 0:
            raise ValueError("fit arrays 'edges', 'S' and 'N' must have one and the same non-empty shape")
        if ndim is not None and edges.ndim != ndim:
            raise ValueError(f"fit.edges: must have {ndim} axis (one fit), got shape {edges.shape}")
        for key, arr in (("S", S), ("N", N)):
            if np.any(arr < 0):
                raise ValueError(f"fit.{key}: standard deviations must be >= 0")
        if np.any(np.diff(edges, axis=-1) < 0):
            raise ValueError("fit.edges: must be ascending")
        return cls(edges=edges, S=S, N=N)


def _noise_from_std(S: np.ndarray) -> np.ndarray:
    S_max = S.max(axis=-1, keepdims=True)
    # Clip at 0: rounding can make S_max^2 - S_b^2 a tiny negative number when S_b == S_max.
    return np.sqrt(np.maximum(S_max**2 - S**2, 0.0))


def fit(v: Any, r: Any, n_bins: int = 10, binning: str = "quantile") -> ASRNFit:
    """Fit ASRN on calibration pairs ``(v_t, r_t)`` (paper eqs. 2-3).

    Args:
        v: update magnitudes, shape ``(..., K)``, finite and non-negative.
        r: the raw rewards that caused them, same shape.
        n_bins: number of bins ``B``; needs ``K >= B``.
        binning: ``"quantile"`` (reference program: equal-count bins by sorted ``v``) or
            ``"uniform"`` (paper text: equal-width bins over the calibrated range of ``v``).

    Returns:
        An :class:`ASRNFit` with arrays of shape ``(..., B)``.
    """
    n_bins = check_int("n_bins", n_bins, minimum=1)
    check_choice("binning", binning, BINNINGS)
    v = check_finite_array("v (update magnitudes)", v)
    r = check_finite_array("r (rewards)", r)
    if v.shape != r.shape:
        raise ValueError(f"v and r must have the same shape, got {v.shape} and {r.shape}")
    if v.ndim == 0:
        raise ValueError("v and r must have at least one axis (the calibration samples)")
    if np.any(v < 0):
        raise ValueError("v (update magnitudes) must be >= 0")
    K = v.shape[-1]
    if K < n_bins:
        raise ValueError(
            f"calibration length K must be >= n_bins ({n_bins}) so that every bin gets a sample, got K = {K}"
        )
    with np.errstate(over="ignore", invalid="ignore"):
        if binning == "quantile":
            edges, S = _fit_quantile(v, r, n_bins)
        else:
            edges, S = _fit_uniform(v, r, n_bins)
        N = _noise_from_std(S)
    if not (np.isfinite(S).all() and np.isfinite(N).all()):
        raise ValueError("r (rewards): too large to fit, their variance overflows the float range")
    return ASRNFit(edges=edges, S=S, N=N)


def _fit_quantile(v: np.ndarray, r: np.ndarray, n_bins: int) -> tuple[np.ndarray, np.ndarray]:
    step = v.shape[-1] // n_bins
    order = np.argsort(v, axis=-1, kind="stable")[..., : n_bins * step]
    v_sorted = np.take_along_axis(v, order, axis=-1).reshape(*v.shape[:-1], n_bins, step)
    r_sorted = np.take_along_axis(r, order, axis=-1).reshape(*r.shape[:-1], n_bins, step)
    return v_sorted[..., 0].copy(), r_sorted.std(axis=-1)


def _fit_uniform(v: np.ndarray, r: np.ndarray, n_bins: int) -> tuple[np.ndarray, np.ndarray]:
    lo = v.min(axis=-1, keepdims=True)
    hi = v.max(axis=-1, keepdims=True)
    edges = lo + (hi - lo) * (np.arange(n_bins) / n_bins)
    member = bin_index(v, edges[..., None, :])[..., None] == np.arange(n_bins)  # (..., K, B)
    count = member.sum(axis=-2)
    safe = np.maximum(count, 1)
    mean = np.where(member, r[..., None], 0.0).sum(axis=-2) / safe
    var = np.where(member, (r[..., None] - mean[..., None, :]) ** 2, 0.0).sum(axis=-2) / safe
    return edges, np.sqrt(var)


def bin_index(v: Any, edges: Any) -> np.ndarray:
    """The bin of each update magnitude: the largest ``b`` with ``edges[b] <= v``, else 0.

    ``edges`` has shape ``(..., B)``, ascending; ``v`` broadcasts against ``edges[..., 0]``.
    The top bin is open-ended. Among equal edges, ``v`` lands in the last of them.
    """
    v = np.asarray(v, dtype=np.float64)
    edges = np.asarray(edges, dtype=np.float64)
    if not np.isfinite(v).all():
        raise ValueError("v (update magnitudes) must be finite, got NaN or infinity")
    if edges.ndim == 1:
        idx = np.searchsorted(edges, v, side="right") - 1
    else:
        idx = np.sum(edges <= v[..., None], axis=-1) - 1
    return np.maximum(idx, 0)


def noise_std(v: Any, fitted: ASRNFit) -> np.ndarray:
    """``N_b`` of the bin of each ``v``."""
    idx = bin_index(v, fitted.edges)
    if fitted.N.ndim == 1:
        return fitted.N[idx]
    return np.take_along_axis(fitted.N, idx[..., None], axis=-1)[..., 0]


def noised_rewards(r: Any, v: Any, fitted: ASRNFit, rng: np.random.Generator) -> np.ndarray:
    """Paper eq. 4: ``r' ~ Normal(r, N_b^2)`` with ``b`` the bin of ``v``."""
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {rng!r}")
    r = check_finite_array("r (rewards)", r)
    v = check_finite_array("v (update magnitudes)", v)
    if np.any(v < 0):
        raise ValueError("v (update magnitudes) must be >= 0")
    scale = noise_std(v, fitted)
    with np.errstate(over="ignore", invalid="ignore"):
        out = r + scale * rng.standard_normal(np.shape(scale))
    return _finite_noised(out)


def _finite_noised(out: Any) -> Any:
    # Rewards near the float range's end (1e308) plus noise overflow to infinity.
    if not np.isfinite(out).all():
        raise ValueError("noised rewards overflow the float range (rewards too large for the noise added)")
    return out


# --------------------------------------------------------------------------------------------
# Stateful scheme for one learner
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ASRNConfig:
    """Settings of one ASRN instance. Defaults are the reference program's."""

    calibration: int = 1000
    """K: rewards recorded before the fit (the reference program uses a tenth of the pulls)."""
    n_bins: int = 10
    """B: number of bins."""
    binning: str = "quantile"
    """``"quantile"`` (reference program) or ``"uniform"`` (equal-width: the paper's text)."""
    wait: int = 0
    """Rewards passed through unrecorded before calibration starts."""
    refit: str = "frozen"
    """``"frozen"``: fit once (the paper). ``"window"``: refit on a moving window of recent pairs,
    for environments that change after the calibration period (a limit the paper names), noising
    throughout. ``"periodic"``: every ``period`` rewards, counted from the start of the previous
    calibration, the paper's procedure starts over (``K`` rewards recorded un-noised, one passed
    unchanged at the fit, then the new fit applies)."""
    window: int | None = None
    """With ``refit="window"``: how many recent pairs a refit uses (default: ``calibration``)."""
    refit_interval: int | None = None
    """With ``refit="window"``: rewards between refits (default: ``window``)."""
    period: int | None = None
    """With ``refit="periodic"`` (required there): ``P > calibration + 1`` rewards from the start of
    one calibration to the start of the next."""
    uniform_sigma: float | None = None
    """A control, not ASRN: after the fit every bin's noise is this one sigma instead of ``N_b``.
    With the sigma set to the RMS noise ASRN added (:attr:`ASRN.noise_rms`) it is the
    ``uniform-matched`` control: the same timing, plumbing and amount of noise, without the
    adaptivity."""

    def __post_init__(self) -> None:
        # strict: the frozen dataclass keeps what it is given, so 1e3 would stay a float.
        check_int("n_bins", self.n_bins, minimum=1, strict=True)
        check_int("calibration", self.calibration, minimum=self.n_bins, strict=True)
        check_int("wait", self.wait, minimum=0, strict=True)
        check_choice("binning", self.binning, BINNINGS)
        check_choice("refit", self.refit, REFITS)
        if self.window is not None:
            check_int("window", self.window, minimum=self.n_bins, strict=True)
        if self.refit_interval is not None:
            check_int("refit_interval", self.refit_interval, minimum=1, strict=True)
        if self.refit != "window":
            for name in ("window", "refit_interval"):
                if getattr(self, name) is not None:
                    raise ValueError(f"{name} applies to refit='window' only; refit is {self.refit!r}")
        if self.refit == "periodic":
            if self.period is None:
                raise ValueError("refit='periodic' needs period (rewards between calibrations, > calibration + 1)")
            check_int("period", self.period, minimum=self.calibration + 2, strict=True)
        elif self.period is not None:
            raise ValueError(f"period applies to refit='periodic' only; refit is {self.refit!r}")
        if self.uniform_sigma is not None:
            check_real("uniform_sigma", self.uniform_sigma, low=0.0)

    def fit(self, v: Any, r: Any) -> ASRNFit:
        """:func:`fit` with these settings; with ``uniform_sigma`` every bin's noise is that sigma."""
        fitted = fit(v, r, self.n_bins, self.binning)
        if self.uniform_sigma is None:
            return fitted
        return ASRNFit(edges=fitted.edges, S=fitted.S, N=np.full_like(fitted.S, self.uniform_sigma))

    @property
    def window_size(self) -> int:
        return self.window if self.window is not None else self.calibration

    @property
    def interval(self) -> int:
        return self.refit_interval if self.refit_interval is not None else self.window_size


class ASRN:
    """ASRN for one learner: feed it ``(v_t, r_t)`` in the order rewards arrive.

    >>> import numpy as np
    >>> scheme = ASRN(ASRNConfig(calibration=20, n_bins=2), rng=np.random.default_rng(0))
    >>> r_used = scheme(v=0.3, r=1.0)  # passes unchanged during calibration
    >>> r_used
    1.0

    Calling the instance with arrays processes a batch in arrival order; it may straddle the end
    of the wait or of calibration.
    """

    def __init__(self, config: ASRNConfig | None = None, rng: np.random.Generator | int | None = None):
        self.config = _check_config(config if config is not None else ASRNConfig())
        if rng is None or isinstance(rng, (int, np.integer)):
            rng = np.random.default_rng(rng)
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator or an integer seed, got {rng!r}")
        self.rng = rng
        self.seen = 0
        """Rewards seen so far, in every phase."""
        self._v: list[float] = []
        self._r: list[float] = []
        self._fit: ASRNFit | None = None
        self._since_fit = 0
        self._start = self.config.wait
        """Rewards seen when the current calibration began (``refit="periodic"`` starts over)."""
        self.noised = 0
        """Rewards noised so far (the apply phase)."""
        self.noise_var_sum = 0.0
        """Sum of ``N_b^2`` over the noised rewards: see :attr:`noise_rms`."""

    # -- phases ------------------------------------------------------------------------------

    @property
    def phase(self) -> str:
        """``"wait"``, ``"calibration"`` or ``"apply"``."""
        if self._fit is not None:
            return "apply"
        return "wait" if self.seen < self.config.wait else "calibration"

    @property
    def calibrated(self) -> bool:
        return self._fit is not None

    @property
    def fitted(self) -> ASRNFit:
        """The fitted state. Raises :class:`ValueError` before calibration has ended."""
        if self._fit is None:
            remaining = self._start + self.config.calibration + 1 - self.seen
            raise ValueError(
                f"ASRN is not calibrated yet: {remaining} more reward(s) are needed "
                f"(wait={self.config.wait}, calibration={self.config.calibration})"
            )
        return self._fit

    @property
    def edges(self) -> np.ndarray:
        return self.fitted.edges

    @property
    def S(self) -> np.ndarray:
        return self.fitted.S

    @property
    def N(self) -> np.ndarray:
        return self.fitted.N

    @property
    def noise_rms(self) -> float:
        """Root mean square of the noise std ``N_b`` over the rewards noised so far (NaN before any).

        Pooled over runs as ``sqrt(sum(noise_var_sum) / sum(noised))``, it is the sigma of the
        ``uniform-matched`` control.
        """
        return float(np.sqrt(self.noise_var_sum / self.noised)) if self.noised else float("nan")

    # -- processing --------------------------------------------------------------------------

    def __call__(self, v: Any, r: Any) -> Any:
        """Return the reward(s) the learner should use in place of ``r``."""
        scalar = np.ndim(r) == 0 and np.ndim(v) == 0
        v_arr = np.atleast_1d(check_finite_array("v (update magnitudes)", v))
        r_arr = np.atleast_1d(check_finite_array("r (rewards)", r))
        if v_arr.shape != r_arr.shape or v_arr.ndim != 1:
            raise ValueError(f"v and r must be scalars or 1-D arrays of one length, got {v_arr.shape}, {r_arr.shape}")
        if np.any(v_arr < 0):
            raise ValueError("v (update magnitudes) must be >= 0")
        out = r_arr.copy()
        snapshot = self._snapshot()
        try:
            with np.errstate(over="ignore", invalid="ignore"):
                i = 0
                while i < len(r_arr):
                    i = self._process_segment(v_arr, r_arr, out, i)
            _finite_noised(out)
        except BaseException:
            self._restore(snapshot)  # a call that raises leaves the scheme as it found it
            raise
        return float(out[0]) if scalar else out

    def _snapshot(self) -> tuple[Any, ...]:
        """What a call may change, cheaply: the buffers only grow at their end within a call (a
        refit replaces them by new lists), so their lengths restore them."""
        return (
            self.seen,
            self._since_fit,
            self._start,
            self._fit,
            self.noised,
            self.noise_var_sum,
            self._v,
            len(self._v),
            self._r,
            len(self._r),
            self.rng.bit_generator.state,
        )

    def _restore(self, snapshot: tuple[Any, ...]) -> None:
        (
            self.seen,
            self._since_fit,
            self._start,
            self._fit,
            self.noised,
            self.noise_var_sum,
            self._v,
            n_v,
            self._r,
            n_r,
            self.rng.bit_generator.state,
        ) = snapshot
        del self._v[n_v:], self._r[n_r:]

    def frozen_noise(self, v: Any) -> np.ndarray:
        """The noise ``N_b z`` (``z`` standard normal) of a batch of update magnitudes, for a fitted,
        frozen scheme: the hot path of a learner that adds the noise to its targets itself.

        The same draws and counts as calling the scheme on the batch (``r' = r + noise``), with one
        cheap check of the batch instead of the per-phase bookkeeping. Raises :class:`ValueError`
        before the fit, for ``refit != "frozen"``, and for a ``v`` that is not a 1-D array of finite
        non-negative numbers.
        """
        if self._fit is None or self.config.refit != "frozen":
            raise ValueError("frozen_noise needs a calibrated scheme with refit='frozen'")
        from asrn._scheme_kernels import frozen_scale  # compiled: one call instead of a dozen numpy ones

        v = np.asarray(v, dtype=np.float64)
        scale = np.empty(v.shape)
        var_sum = frozen_scale(v, self._fit.edges, self._fit.N, scale) if v.ndim == 1 else -1.0
        if var_sum < 0.0:
            raise ValueError("v (update magnitudes) must be a 1-D array of finite numbers >= 0")
        self.seen += v.size
        self.noised += v.size
        self.noise_var_sum += var_sum
        return scale * self.rng.standard_normal(v.shape)

    def apply_frozen(self, v: Any, r: Any) -> np.ndarray:
        """``r' = r + N_b z`` for a batch (see :meth:`frozen_noise`)."""
        r = np.asarray(r, dtype=np.float64)
        if r.shape != np.shape(v):
            raise ValueError(f"v and r must have one shape, got {np.shape(v)} and {r.shape}")
        snapshot = self._snapshot()
        try:
            with np.errstate(over="ignore", invalid="ignore"):
                out = r + self.frozen_noise(v)
            return check_finite_array("noised rewards", out)
        except BaseException:
            self._restore(snapshot)
            raise

    def _count_noised(self, scale: np.ndarray) -> None:
        self.seen += scale.size
        self.noised += scale.size
        self.noise_var_sum += float(np.dot(scale, scale))

    def _process_segment(self, v: np.ndarray, r: np.ndarray, out: np.ndarray, i: int) -> int:
        cfg = self.config
        n = len(r)
        if self._fit is None:
            boundary = self._start + cfg.calibration
            if self.seen < cfg.wait:
                take = min(n - i, cfg.wait - self.seen)
            elif self.seen < boundary:
                take = min(n - i, boundary - self.seen)
                self._v.extend(v[i : i + take].tolist())
                self._r.extend(r[i : i + take].tolist())
            else:
                # The reference program fits at the reward after the K calibration rewards; that
                # reward is neither recorded nor noised.
                self._refit()
                take = 1
            self.seen += take
            return i + take
        if cfg.refit == "frozen":
            take = n - i
        elif cfg.refit == "periodic":
            take = min(n - i, self._start + cfg.period - self.seen)
        else:
            take = min(n - i, cfg.interval - self._since_fit)
        seg = slice(i, i + take)
        scale = noise_std(v[seg], self._fit)
        out[seg] = r[seg] + scale * self.rng.standard_normal(scale.shape)
        self._count_noised(scale)
        if cfg.refit == "window":
            self._v.extend(v[seg].tolist())
            self._r.extend(r[seg].tolist())
            self._since_fit += take
            if self._since_fit >= cfg.interval:
                self._refit()
        if cfg.refit == "periodic" and self.seen == self._start + cfg.period:
            self._start, self._fit = self.seen, None  # the procedure starts over
        return i + take

    def _refit(self) -> None:
        cfg = self.config
        if cfg.refit == "window":  # new lists, not in place: see _snapshot
            self._v, self._r = self._v[-cfg.window_size :], self._r[-cfg.window_size :]
        self._fit = cfg.fit(np.array(self._v), np.array(self._r))
        self._since_fit = 0
        if cfg.refit != "window":
            self._v, self._r = [], []
        _warn_if_no_noise(cfg, self._fit.N, self._fit.S, stacklevel=5)  # the caller of the scheme

    # -- persistence -------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Plain-data state: config, counters, calibration buffer, fit and generator state."""
        return {
            "format": STATE_FORMAT,
            "version": STATE_VERSION,
            "config": asdict(self.config),
            "seen": self.seen,
            "since_fit": self._since_fit,
            "buffer_v": list(self._v),
            "buffer_r": list(self._r),
            "fit": None if self._fit is None else self._fit.to_dict(),
            "rng": _rng_state(self.rng),
            "noised": self.noised,
            "noise_var_sum": self.noise_var_sum,
            "start": self._start,
        }

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> ASRN:
        _check_header(state)
        try:
            config = ASRNConfig(**state["config"])
            scheme = cls(config, rng=_rng_from_state(state["rng"]))
            scheme.seen = check_int("seen", state["seen"])
            scheme._since_fit = check_int("since_fit", state["since_fit"])
            scheme._v = [float(x) for x in state["buffer_v"]]
            scheme._r = [float(x) for x in state["buffer_r"]]
            scheme._fit = None if state["fit"] is None else ASRNFit.from_dict(state["fit"])
            scheme.noised = check_int("noised", state.get("noised", 0), minimum=0)
            scheme._start = check_int("start", state.get("start", config.wait), minimum=config.wait)
            scheme.noise_var_sum = check_real("noise_var_sum", state.get("noise_var_sum", 0.0), low=0.0)
        except (KeyError, TypeError) as err:
            raise ValueError(f"ASRN state is incomplete or malformed: {err!r}") from err
        scheme._check_state()
        return scheme

    def _check_state(self) -> None:
        """Refuse a restored state no run of the scheme could have reached, naming the field."""
        cfg = self.config
        if len(self._v) != len(self._r):
            raise ValueError("ASRN state is malformed: calibration buffers differ in length")
        check_finite_array("buffer_v", self._v)
        check_finite_array("buffer_r", self._r)
        if any(x < 0 for x in self._v):
            raise ValueError("buffer_v: update magnitudes must be >= 0")
        boundary = self._start + cfg.calibration
        if self._fit is None:
            if self.seen > boundary:
                raise ValueError(f"seen: {self.seen} rewards is past calibration ({boundary}) but the state has no fit")
            expected = max(0, self.seen - self._start)
            if len(self._v) != expected:
                raise ValueError(f"buffer_v: holds {len(self._v)} pairs, {expected} expected after {self.seen} rewards")
            return
        if self._fit.n_bins != cfg.n_bins:
            raise ValueError(f"fit: has {self._fit.n_bins} bins, the config says n_bins={cfg.n_bins}")
        _check_noise(self._fit, cfg.uniform_sigma)
        if self.seen <= boundary:
            raise ValueError(f"seen: {self.seen} rewards is not past calibration ({boundary}) but the state has a fit")
        limit = cfg.window_size + cfg.interval if cfg.refit == "window" else 0
        if len(self._v) > limit:
            raise ValueError(f"buffer_v: overfull, {len(self._v)} pairs where at most {limit} are kept")
        if cfg.refit == "window" and self._since_fit > cfg.interval:
            raise ValueError(f"since_fit: {self._since_fit} is past the refit interval ({cfg.interval})")
        if self.noised > self.seen:
            raise ValueError(f"noised: {self.noised} is more than the rewards seen ({self.seen})")

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the state as JSON, atomically (a crash never leaves half a file behind)."""
        write_json_atomic(path, self.state_dict())

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> ASRN:
        return cls.from_state_dict(read_json(path, what="ASRN state file"))


class ASRNBatch:
    """``n`` independent ASRN instances stepped in lockstep: each sees one reward per step.

    The vectorised form used when many agents learn side by side (every agent owns its own
    calibration and fit, all agents are in the same phase at every step), with every refit
    strategy of :class:`ASRN` and the same draws: with ``n = 1`` it is :class:`ASRN`.
    """

    def __init__(self, n: int, config: ASRNConfig, rng: np.random.Generator):
        self.n = check_int("n", n, minimum=1)
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator, got {rng!r}")
        self.config = _check_config(config)
        self.rng = rng
        self.seen = 0
        capacity = config.window_size if config.refit == "window" else config.calibration
        # The two buffers, and the fit's copies and sorts of them (the uniform binning's per-bin masks).
        per_bin = 17 * config.n_bins if config.binning == "uniform" else 0
        check_memory(float(self.n) * capacity * (16 + 64 + per_bin), f"an ASRNBatch of {self.n} x {capacity} pairs")
        self._v = np.empty((capacity, self.n))
        self._r = np.empty((capacity, self.n))
        self._count = 0
        """Pairs recorded since the buffer was last emptied (the window keeps only the last ones)."""
        self._start = config.wait
        self._since_fit = 0
        self.fitted: ASRNFit | None = None

    @property
    def calibrated(self) -> bool:
        return self.fitted is not None

    def __call__(self, v: np.ndarray, r: np.ndarray) -> np.ndarray:
        """One step: ``v`` and ``r`` of shape ``(n,)``; returns the rewards to learn from."""
        v = check_finite_array("v (update magnitudes)", v)
        r = check_finite_array("r (rewards)", r)
        if v.shape != (self.n,) or r.shape != (self.n,):
            raise ValueError(f"v and r must have shape ({self.n},), got {v.shape} and {r.shape}")
        if np.any(v < 0):
            raise ValueError("v (update magnitudes) must be >= 0")
        # A step that raises (noised rewards beyond the float range, a fit that overflows) leaves
        # the batch as it found it: its counters, generator and the buffer row it may overwrite.
        row = self._count % self._v.shape[0]
        snapshot = (
            self.seen,
            self._start,
            self.fitted,
            self._count,
            self._since_fit,
            self.rng.bit_generator.state,
            self._v[row].copy(),
            self._r[row].copy(),
        )
        try:
            return self._step(v, r)
        except BaseException:
            (
                self.seen,
                self._start,
                self.fitted,
                self._count,
                self._since_fit,
                self.rng.bit_generator.state,
                self._v[row],
                self._r[row],
            ) = snapshot
            raise

    def _step(self, v: np.ndarray, r: np.ndarray) -> np.ndarray:
        cfg = self.config
        t = self.seen - self._start
        self.seen += 1
        if cfg.refit == "periodic" and t == cfg.period:
            self._start, t, self.fitted = self.seen - 1, 0, None  # the procedure starts over
        if self.fitted is not None:
            scale = noise_std(v, self.fitted)
            with np.errstate(over="ignore", invalid="ignore"):
                out = _finite_noised(r + scale * self.rng.standard_normal(self.n))
            if cfg.refit == "window":
                self._record(v, r)
                self._since_fit += 1
                if self._since_fit == cfg.interval:
                    self._refit()
            return out
        if 0 <= t < cfg.calibration:
            self._record(v, r)
        elif t == cfg.calibration:
            # The fit happens at the reward after the K calibration rewards, which passes unchanged.
            self._refit()
        return r

    def _record(self, v: np.ndarray, r: np.ndarray) -> None:
        row = self._count % self._v.shape[0]
        self._v[row] = v
        self._r[row] = r
        self._count += 1

    def _refit(self) -> None:
        """Fit on the last pairs recorded, in arrival order (the window's oldest first)."""
        cfg = self.config
        capacity = self._v.shape[0]
        order = np.arange(min(self._count, capacity))
        if self._count > capacity:
            order = np.roll(order, -(self._count % capacity))
        self.fitted = cfg.fit(self._v[order].T, self._r[order].T)
        self._since_fit = 0
        if cfg.refit != "window":
            self._count = 0
        _warn_if_no_noise(cfg, self.fitted.N, self.fitted.S, stacklevel=5)  # __call__ -> _step -> _refit


class NoNoiseWarning(UserWarning):
    """ASRN's fit adds no noise: every bin's rewards have the same spread, so every ``N_b = 0``."""


def _warn_if_no_noise(cfg: ASRNConfig, N: np.ndarray, S: np.ndarray, stacklevel: int) -> None:
    # For a batch, only when no agent's fit adds noise.
    if cfg.uniform_sigma is None and not np.any(N > 0):
        warnings.warn(
            f"ASRN adds no noise: every bin's rewards have the same spread (S_max = {float(np.max(S)):.3g}), so "
            "every N_b = 0 and the rewards pass unchanged. ASRN acts where rewards differ in spread across "
            "bins of v (a constant reward, as on CartPole, never does)",
            NoNoiseWarning,
            stacklevel=stacklevel,
        )


# --------------------------------------------------------------------------------------------
# Uniform-noise baseline
# --------------------------------------------------------------------------------------------


@dataclass
class UniformNoise:
    """The non-adaptive baseline: ``r' ~ Normal(r, sigma^2)`` for every reward.

    The paper's "reward noising, sigma = 0.1" curve. ``v`` is accepted and ignored so that the
    baseline is a drop-in for :class:`ASRN`.
    """

    sigma: float
    rng: np.random.Generator = field(default_factory=np.random.default_rng)

    def __post_init__(self) -> None:
        self.sigma = check_real("sigma", self.sigma, low=0.0)
        if isinstance(self.rng, (int, np.integer)):
            self.rng = np.random.default_rng(self.rng)

    def __call__(self, v: Any, r: Any) -> Any:
        scalar = np.ndim(r) == 0
        r_arr = check_finite_array("r (rewards)", r)
        with np.errstate(over="ignore", invalid="ignore"):
            out = _finite_noised(r_arr + self.sigma * self.rng.standard_normal(r_arr.shape))
        return float(out) if scalar else out


# --------------------------------------------------------------------------------------------
# Plain-data helpers
# --------------------------------------------------------------------------------------------


def _check_config(config: Any) -> ASRNConfig:
    if not isinstance(config, ASRNConfig):
        raise TypeError(f"config must be an ASRNConfig, got {type(config).__name__}")
    return config


_NOISE_RTOL = 1e-9
"""How far a saved ``N`` may be from what its ``S`` gives (rounding of a JSON round trip, or of the
compiled simulator's fit, is ~1e-16): relative to ``S_max^2``, on the squares."""


def _check_noise(fitted: ASRNFit, uniform_sigma: float | None) -> None:
    """Refuse a fit whose ``N`` no fit makes from its ``S``: ``N_b = sqrt(S_max^2 - S_b^2)``, or the
    one ``uniform_sigma`` in every bin for that control, to rounding."""
    S, N = fitted.S, fitted.N
    if uniform_sigma is not None:
        if not np.allclose(N, uniform_sigma, rtol=1e-12, atol=0.0):
            raise ValueError(f"fit.N: must be uniform_sigma = {uniform_sigma:g} in every bin (the config's control)")
        return
    S_max2 = S.max(axis=-1, keepdims=True) ** 2
    gap = np.abs(N**2 + S**2 - S_max2)
    if np.any(gap > _NOISE_RTOL * np.maximum(S_max2, np.finfo(float).tiny)):
        raise ValueError("fit.N: contradicts fit.S, it must be N_b = sqrt(S_max^2 - S_b^2) in every bin")


def _check_words(node: Any, where: str) -> None:
    """Every number of a bit generator's state is a word: an integer >= 0 (``has_uint32`` 0 or 1)."""
    if isinstance(node, dict):
        for key, value in node.items():
            if where == "rng" and key == "bit_generator":
                continue
            _check_words(value, f"{where}.{key}")
        return
    if isinstance(node, (list, tuple, np.ndarray)):
        for i, value in enumerate(np.asarray(node, dtype=object).ravel()):
            _check_words(value, f"{where}[{i}]")
        return
    if isinstance(node, (bool, np.bool_)) or not isinstance(node, numbers.Integral) or int(node) < 0:
        shown = repr(node) if len(repr(node)) <= 40 else repr(node)[:37] + "..."
        raise ValueError(f"{where}: must be an integer >= 0, got {shown}")
    if where == "rng.has_uint32" and int(node) not in (0, 1):
        raise ValueError(f"{where}: must be 0 or 1, got {int(node)}")


def _rng_state(rng: np.random.Generator) -> dict[str, Any]:
    return dict(rng.bit_generator.state)


def _rng_from_state(state: dict[str, Any]) -> np.random.Generator:
    name = state.get("bit_generator") if isinstance(state, dict) else None
    bit_gen_cls = getattr(np.random, str(name), None)
    if bit_gen_cls is None or not isinstance(bit_gen_cls, type) or not issubclass(bit_gen_cls, np.random.BitGenerator):
        raise ValueError(f"ASRN state names an unknown bit generator: {name!r}")
    _check_words(state, "rng")
    bit_gen = bit_gen_cls()
    try:
        bit_gen.state = state
    except (OverflowError, ValueError, TypeError, KeyError) as err:
        raise ValueError(f"rng: the state does not fit {name}: {err}") from None
    return np.random.Generator(bit_gen)


def _check_header(state: Any) -> None:
    if not isinstance(state, dict) or state.get("format") != STATE_FORMAT:
        raise ValueError(f"not an ASRN state (expected format {STATE_FORMAT!r})")
    if state.get("version") not in (1, STATE_VERSION):
        raise ValueError(
            f"ASRN state has version {state.get('version')!r}; this asrn reads versions 1 to {STATE_VERSION}"
        )
