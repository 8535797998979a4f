"""The JAX scheme's numbers against asrn.scheme over float32's whole range (fit, noise, RMS), refused
rewards leaving the state as the reference leaves it, counters that cannot wrap, noise sums the
same for a run alone or among others under vmap, values float32 cannot hold refused by name, and
the allocation controls (inverted bins, noise only on marked samples)."""

from __future__ import annotations

import math

import numpy as np
import pytest

jax = pytest.importorskip("jax")
import jax.numpy as jnp  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from asrn.jax import scheme as js  # noqa: E402
from asrn.scheme import ASRN, ASRNConfig  # noqa: E402
from asrn.scheme import fit as fit_ref  # noqa: E402

F32_MAX = float(np.finfo(np.float32).max)


def _stream(n: int, seed: int, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """float32-representable (v, r) of magnitude ``scale``, spread growing with v, ties at v = 0."""
    rng = np.random.default_rng(seed)
    v = rng.exponential(1.0, n)
    v[rng.random(n) < 0.2] = 0.0
    r = rng.normal(0.0, 1.0, n) * (0.5 + v)
    r[v == 0.0] = 0.0
    return (v * scale).astype(np.float32).astype(np.float64), (r * scale).astype(np.float32).astype(np.float64)


def _assert_noise_close(N_jax: np.ndarray, N_ref: np.ndarray, S_ref: np.ndarray) -> None:
    """``N_b`` to float32 rounding: the variances ``N_b^2``, relative to ``S_max^2`` (their float32
    error scales with it), and ``N_b = 0`` exactly where the reference has it."""
    S_max = float(np.max(S_ref))
    assert np.isfinite(N_jax).all()
    if S_max == 0:
        assert (N_jax == 0).all()
        return
    np.testing.assert_allclose((N_jax / S_max) ** 2, (N_ref / S_max) ** 2, rtol=0, atol=1e-5)
    assert np.array_equal(N_jax == 0, N_ref == 0)


_fit = jax.jit(js.fit, static_argnums=2)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(exponent=st.integers(-35, 35), seed=st.integers(0, 2**32 - 1), shift=st.floats(-100.0, 100.0))
def test_fit_matches_the_reference_at_every_magnitude(exponent, seed, shift):
    """Rewards of magnitude 1e-35 to 1e37 (squares far outside float32), offset by up to 100 times it: the same
    edges and, to float32 rounding, the same N_b as the float64 reference."""
    v, r = _stream(60, seed, scale=10.0**exponent)
    r = np.float32(r + shift * 10.0**exponent).astype(np.float64)
    ref = fit_ref(v, r, 6)
    edges, N = (np.asarray(x, np.float64) for x in _fit(jnp.float32(v), jnp.float32(r), 6))
    np.testing.assert_array_equal(edges, ref.edges)
    _assert_noise_close(N, ref.N, ref.S)


def test_fit_of_rewards_at_float32s_ends():
    """Rewards of about 1e20 (squares overflow float32) and 1e-30 (squares underflow): fits that
    once gave NaN or zero noise in every bin."""
    for scale in (1e20, 3e37, 1e-30):
        v, r = _stream(40, seed=1, scale=scale)
        ref = fit_ref(v, r, 4)
        _, N = _fit(jnp.float32(v), jnp.float32(r), 4)
        assert (np.asarray(N) > 0).any()
        _assert_noise_close(np.asarray(N, np.float64), ref.N, ref.S)
    # The largest spread float32 holds: rewards at +-F32_MAX in one bin.
    v = jnp.float32(np.arange(8.0))
    r = jnp.float32([F32_MAX, -F32_MAX, 0, 0, 1, -1, 0, 0])
    edges, N = _fit(v, r, 4)
    np.testing.assert_allclose(np.asarray(N, np.float64), [0, F32_MAX, F32_MAX, F32_MAX], rtol=1e-6)


def _run(cfg: ASRNConfig, v: np.ndarray, r: np.ndarray, size: int, noise: js.NoiseParams, key_seed: int = 3):
    """The stream through both implementations in batches of ``size``: (reference, JAX state,
    reference outputs, JAX outputs)."""
    ref = ASRN(cfg, rng=np.random.default_rng(1))
    params = js.SchemeParams.from_config(cfg)
    state = js.init(params)
    key = jax.random.key(key_seed)
    out_ref, out_jax = [], []
    for b, i in enumerate(range(0, len(v), size)):
        out_ref.append(np.atleast_1d(ref(v[i : i + size], r[i : i + size])))
        state, out = js.apply(params, state, v[i : i + size], r[i : i + size], jax.random.fold_in(key, b), noise)
        out_jax.append(np.asarray(out))
    return ref, state, np.concatenate(out_ref), np.concatenate(out_jax)


MAGNITUDE_CFGS = [
    ASRNConfig(calibration=40, n_bins=4, wait=3),
    ASRNConfig(calibration=30, n_bins=3, refit="periodic", period=70),
]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(exponent=st.integers(-30, 36), seed=st.integers(0, 2**32 - 1), which=st.integers(0, 1))
def test_apply_matches_the_reference_at_every_magnitude(exponent, seed, which):
    """The whole scheme on streams of magnitude 1e-30 to 1e36: the same rewards pass and are
    noised, the same edges, N_b and noised count, and the noise RMS to float32 rounding."""
    cfg = MAGNITUDE_CFGS[which]
    v, r = _stream(200, seed, scale=10.0**exponent)
    ref, state, out_ref, out_jax = _run(cfg, v, r, 10, js.noise_params("asrn"))
    assert np.isfinite(out_jax).all()
    np.testing.assert_array_equal(out_jax != np.float32(r), out_ref != r)
    np.testing.assert_array_equal(np.asarray(state.edges), ref.edges.astype(np.float32))
    _assert_noise_close(np.asarray(state.noise, np.float64), ref.N, ref.S)
    assert int(state.n_noised) == ref.noised
    # The RMS, on the device (float32) and from the host's exact sums (float64).
    np.testing.assert_allclose(float(js.rms(state)), ref.noise_rms, rtol=2e-5)
    np.testing.assert_allclose(float(np.sqrt(state.noise_sq_sum / state.n_noised)), ref.noise_rms, rtol=2e-5)


def test_a_refused_reward_changes_nothing_but_its_own_output():
    """A NaN reward, an infinite one, a NaN and a negative update during calibration, and a NaN
    reward after it: NaN out for those five, and every other number as the reference gives it on
    the stream without them (the reference refuses each with ValueError, its state unchanged)."""
    cfg = ASRNConfig(calibration=40, n_bins=4, wait=3)
    v, r = _stream(200, seed=5)
    bad = np.array([5, 17, 18, 30, 150])
    v_bad, r_bad = v.copy(), r.copy()
    r_bad[5], r_bad[17], v_bad[18], v_bad[30], r_bad[150] = np.nan, np.inf, np.nan, -1.0, np.nan
    clean = np.setdiff1d(np.arange(200), bad)
    ref = ASRN(cfg, rng=np.random.default_rng(1))
    with pytest.raises(ValueError):
        ref(v_bad[:20], r_bad[:20])
    assert ref.seen == 0  # refused whole, nothing moved
    out_ref = ref(v[clean], r[clean])
    params = js.SchemeParams.from_config(cfg)
    for size in (1, 10, 200):
        state = js.init(params)
        outs = []
        for b, i in enumerate(range(0, 200, size)):
            state, out = js.apply(
                params, state, v_bad[i : i + size], r_bad[i : i + size], jax.random.key(b), js.noise_params("asrn")
            )
            outs.append(np.asarray(out))
        out = np.concatenate(outs)
        np.testing.assert_array_equal(np.flatnonzero(np.isnan(out)), bad)
        assert int(state.n_refused) == len(bad)
        np.testing.assert_array_equal(np.asarray(state.edges), ref.edges.astype(np.float32))
        assert float(np.min(state.edges)) >= 0.0  # the negative update is no bin edge
        _assert_noise_close(np.asarray(state.noise, np.float64), ref.N, ref.S)
        assert int(state.n_noised) == ref.noised and int(state.count) == ref.seen
        np.testing.assert_array_equal(out[clean] != np.float32(r[clean]), out_ref != r[clean])
        np.testing.assert_allclose(float(js.rms(state)), ref.noise_rms, rtol=1e-5)


def test_a_noised_value_beyond_float32_is_refused_not_infinite():
    """Rewards near float32's end plus noise of the same size overflow where z > 0.13: NaN, counted
    as refused and not as noised, and the noise sum stays finite."""
    params = js.SchemeParams(calibration=20, n_bins=2)
    v = np.float32(np.r_[np.zeros(10), np.ones(10), np.zeros(60)])  # bin 0 gets N = S_max = 3e38
    r = np.float32(np.r_[np.zeros(10), np.tile([3e38, -3e38], 5), np.full(60, 3e38)])
    state, out = js.apply(params, js.init(params), v, r, jax.random.key(0), js.noise_params("asrn"))
    out = np.asarray(out)
    np.testing.assert_array_equal(out[:21], r[:21])
    over = np.isnan(out[21:])
    assert 10 < over.sum() < 49 and (np.abs(out[21:][~over]) <= F32_MAX).all()
    assert int(state.n_refused) == over.sum() and int(state.n_noised) == 59 - over.sum()
    assert np.isfinite(state.noise_sq_sum)


def test_counters_do_not_wrap():
    """The noised count past 2**31 (int32's end) and a phase counter at int32's end: exact counts,
    and the fitted scheme still noises every reward."""
    params = js.SchemeParams(calibration=8, n_bins=2)
    v, r = _stream(20, seed=2)
    state, _ = js.apply(params, js.init(params), v[:9], r[:9], jax.random.key(0), js.noise_params("asrn"))
    assert bool(state.fitted)
    state = state._replace(n_noised=jnp.int32(2**31 - 3), count=jnp.int32(2**31 - 2))
    for k in range(3):
        state, out = js.apply(
            params, state, v[9:19], r[9:19], jax.random.key(k + 1), js.noise_params("uniform-matched", 1.0, 0.5)
        )
        assert (np.asarray(out) != np.float32(r[9:19])).all()
    assert int(state.n_noised) == 2**31 - 3 + 30
    assert state.n_noised.dtype == np.int64 and bool(state.fitted)


def _scan_run(params, noise, key, v, r, marked=None):
    """A stream through lax.scan, one batch (a row of ``v``) per call, with marks if given."""

    def body(state, x):
        t, vb, rb, mb = x
        extra = () if mb is None else (mb,)
        return js.apply(params, state, vb, rb, jax.random.fold_in(key, t), noise, *extra)

    xs = (jnp.arange(v.shape[0]), v, r, marked)
    return jax.lax.scan(body, js.init(params), xs)


def test_noise_sums_are_the_same_alone_or_among_six():
    """One seed's noise-variance sum, bit for bit, run alone, alone under vmap and among six under
    vmap, one reward per call and 16 per call (a sum that let the compiler fuse the square into
    the add differed at float32 rounding with the batch)."""
    params = js.SchemeParams(calibration=50, n_bins=5)
    for n, cond in ((1, js.noise_params("asrn")), (16, js.noise_params("asrn", 2.0))):
        rng = np.random.default_rng(n)
        S, T = 6, 100
        v = np.abs(rng.standard_normal((S, T, n))).astype(np.float32)
        r = (rng.standard_normal((S, T, n)) * (0.3 + v)).astype(np.float32)
        keys = jax.vmap(jax.random.key)(jnp.arange(S))
        many = js.stack_noise_params([cond] * S)
        batched = jax.jit(jax.vmap(_scan_run, in_axes=(None, 0, 0, 0, 0)), static_argnums=0)
        six, out6 = batched(params, many, keys, v, r)
        alone = jax.jit(_scan_run, static_argnums=0)
        sums, solos = [], []
        for s in range(S):
            one, out1 = batched(params, js.stack_noise_params([cond]), keys[s : s + 1], v[s : s + 1], r[s : s + 1])
            solo, out_solo = alone(params, cond, keys[s], v[s], r[s])
            sums.append((float(one.noise_sq_sum[0]), float(six.noise_sq_sum[s]), float(solo.noise_sq_sum)))
            solos.append(solo)
            np.testing.assert_array_equal(np.asarray(out1[0]), np.asarray(out6[s]))
            np.testing.assert_array_equal(np.asarray(out_solo), np.asarray(out6[s]))
        assert all(a == b == c for a, b, c in sums), sums
        for s, solo in enumerate(solos):  # and within float32 rounding of the float64 sum of the same sigmas
            N = np.asarray(solo.noise, np.float64)
            b = np.maximum(np.sum(np.asarray(solo.edges)[None] <= v[s].reshape(-1)[:, None], -1) - 1, 0)
            sig = np.float32(cond.asrn_scale) * N[b][51:]
            np.testing.assert_allclose(float(solo.noise_sq_sum), np.sum(sig.astype(np.float64) ** 2), rtol=1e-6)


def test_a_long_noise_sum_is_compensated():
    """2**17 calls of one reward each: the sum of the noise variances equals the float64 sum of
    the same float32 sigmas to float32 rounding (a plain float32 running sum drifts far from it)."""
    params = js.SchemeParams(calibration=10, n_bins=2)
    T = 2**17
    v = jnp.float32(np.random.default_rng(0).exponential(1.0, (T, 1)))
    noise = js.noise_params("uniform-matched", 1.0, 0.3)
    state, _ = jax.jit(_scan_run, static_argnums=0)(params, noise, jax.random.key(0), v, v)
    n = T - 11
    assert int(state.n_noised) == n
    expected = n * float(np.float32(0.3)) ** 2
    np.testing.assert_allclose(float(state.noise_sq_sum), expected, rtol=2e-7)


def test_values_float32_cannot_hold_are_refused_by_name():
    params = js.SchemeParams(calibration=4, n_bins=2)
    state = js.init(params)
    noise = js.noise_params("asrn")
    with pytest.raises(ValueError, match=r"r \(rewards\): 1e\+39 does not fit float32"):
        js.apply(params, state, np.ones(3), np.array([1.0, 1e39, 2.0]), jax.random.key(0), noise)
    with pytest.raises(ValueError, match=r"v \(update magnitudes\): 1e-40 does not fit float32"):
        js.apply(params, state, np.array([0.0, 1e-40, 1.0]), np.ones(3), jax.random.key(0), noise)
    with pytest.raises(ValueError, match=r"uniform_sigma \(amount 4\) = 1\.2e\+39 does not fit float32"):
        js.noise_params("uniform-matched", 4.0, 3e38)
    with pytest.raises(ValueError, match=r"asrn_scale \(amount 1e-40\)"):
        js.noise_params("asrn", 1e-40)
    # float32 inputs, and the non-finite values that are refused rewards, pass the check.
    _, out = js.apply(
        params, state, np.float32([1, np.nan, 2]), np.array([np.inf, 0.0, 1e30]), jax.random.key(0), noise
    )
    np.testing.assert_array_equal(np.isnan(np.asarray(out)), [True, True, False])


ALLOC = js.SchemeParams(calibration=40, n_bins=4)


def test_inverted_reverses_the_bins():
    """On one draw: inverted gives the reward of bin b the noise asrn gives bin B-1-b, from the
    same fit, and keeps asrn's phases."""
    n, passed = 200, 41
    v, r = _stream(n, seed=8)
    key = jax.random.key(4)
    z = np.asarray(jax.random.normal(key, (n,), jnp.float32), np.float64)
    st_a, out_a = js.apply(ALLOC, js.init(ALLOC), v, r, key, js.noise_params("asrn"))
    st_i, out_i = js.apply(ALLOC, js.init(ALLOC), v, r, key, js.noise_params("inverted"))
    np.testing.assert_array_equal(st_i.noise, st_a.noise)
    N = np.asarray(st_a.noise, np.float64)
    assert N[0] != N[-1]  # the stream's spread grows with v: the bins' noise differs
    b = np.asarray(js.bin_index(jnp.float32(v), st_a.edges))
    d_a, d_i = np.asarray(out_a, np.float64) - np.float32(r), np.asarray(out_i, np.float64) - np.float32(r)
    np.testing.assert_allclose(d_a[passed:], N[b][passed:] * z[passed:], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(d_i[passed:], N[3 - b][passed:] * z[passed:], rtol=1e-5, atol=1e-6)
    assert (d_i[:passed] == 0).all() and int(st_i.n_noised) == int(st_a.n_noised) == n - passed
    np.testing.assert_allclose(float(js.rms(st_i)), math.sqrt(np.mean(N[3 - b][passed:] ** 2)), rtol=1e-5)


def test_oracle_noises_only_the_marked_samples():
    """oracle-boring: marked apply-phase samples get sigma z, every unmarked one passes exactly
    and is not counted as noised; without marks nothing is noised; the other conditions ignore
    the marks."""
    n, passed = 200, 41
    v, r = _stream(n, seed=9)
    marked = np.random.default_rng(3).random(n) < 0.4
    key = jax.random.key(6)
    z = np.asarray(jax.random.normal(key, (n,), jnp.float32), np.float64)
    oracle = js.noise_params("oracle-boring", 2.0, 0.5)
    st, out = js.apply(ALLOC, js.init(ALLOC), v, r, key, oracle, marked)
    d = np.asarray(out, np.float64) - np.float32(r)
    on = marked & (np.arange(n) >= passed)
    assert (d[~on] == 0).all() and (d[on] != 0).all()
    np.testing.assert_allclose(d[on], 1.0 * z[on], rtol=1e-5)
    assert int(st.n_noised) == on.sum() and math.isclose(float(js.rms(st)), 1.0, rel_tol=1e-6)
    st_none, out_none = js.apply(ALLOC, js.init(ALLOC), v, r, key, oracle)
    np.testing.assert_array_equal(np.asarray(out_none), np.float32(r))
    assert int(st_none.n_noised) == 0 and math.isnan(float(js.rms(st_none)))
    for name in ("asrn", "inverted", "uniform"):
        with_marks = js.apply(ALLOC, js.init(ALLOC), v, r, key, js.noise_params(name), marked)[1]
        without = js.apply(ALLOC, js.init(ALLOC), v, r, key, js.noise_params(name))[1]
        np.testing.assert_array_equal(np.asarray(with_marks), np.asarray(without))


def test_allocation_controls_are_numbers_in_one_compiled_program():
    """Every condition, the allocation controls included, runs in one compile of a vmapped scan,
    each row equal to that condition alone."""
    params = js.SchemeParams(calibration=24, n_bins=4)
    v, r = (jnp.float32(x).reshape(30, 4) for x in _stream(120, seed=11))
    marked = jnp.asarray(np.random.default_rng(0).random((30, 4)) < 0.5)
    conds = [
        js.noise_params("none"),
        js.noise_params("asrn", 2.0),
        js.noise_params("uniform-matched", 1.0, 0.4),
        js.noise_params("uniform"),
        js.noise_params("inverted", 1.5),
        js.noise_params("oracle-boring", 1.0, 0.7),
    ]
    run = jax.jit(_scan_run, static_argnums=0)
    over = jax.jit(jax.vmap(_scan_run, in_axes=(None, 0, None, None, None, None)), static_argnums=0)
    states, outs = over(params, js.stack_noise_params(conds), jax.random.key(1), v, r, marked)
    before = run._cache_size()
    for j, cond in enumerate(conds):
        st, out = run(params, cond, jax.random.key(1), v, r, marked)
        np.testing.assert_allclose(np.asarray(outs[j]), np.asarray(out), rtol=1e-6, atol=1e-6)
        assert int(states.n_noised[j]) == int(st.n_noised)
    assert run._cache_size() == before + 1  # one compile for all six conditions


def test_noise_params_of_the_allocation_controls():
    assert js.noise_params("inverted", 0.5) == (0.5, 0, 0, 1, 0)
    assert js.noise_params("oracle-boring", 2.0, 0.25) == (0, 0.5, 0, 0, 1)
    with pytest.raises(ValueError, match="'oracle-boring' needs sigma_matched"):
        js.noise_params("oracle-boring")
    # Built from three numbers (as before the controls), the two others are 0 in their shape.
    three = js.NoiseParams(jnp.ones(3), jnp.zeros(3), jnp.zeros(3))
    assert three.inverted.shape == three.marked_only.shape == (3,) and not np.any(three.inverted)
    assert js.NoiseParams(np.float32(1), 0, 0).inverted.shape == ()
