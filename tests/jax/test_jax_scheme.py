"""The JAX scheme against asrn.scheme on the same streams (phases, recorded pairs, edges, noise,
the calibration boundary, the wait, periodic restarts), the noise's distribution, conditions as
numbers, vmap/scan/jit equal to one call at a time, determinism, the fit running only when due,
and refused configurations."""

from __future__ import annotations

import math
import re
from dataclasses import replace
from functools import partial

import numpy as np
import pytest

jax = pytest.importorskip("jax")
import jax.numpy as jnp  # noqa: E402

from asrn.jax import scheme as js  # noqa: E402
from asrn.jax.seeding import seed_keys, split_streams  # noqa: E402
from asrn.scheme import ASRN, ASRNConfig  # noqa: E402
from asrn.scheme import fit as fit_ref  # noqa: E402


def _stream(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """float32-representable (v, r): the float64 reference then bins exactly as float32 does.
    Rewards' spread grows with v, and a run of v = 0 with r = 0 (a deterministic arm) makes ties."""
    rng = np.random.default_rng(seed)
    v = rng.exponential(1.0, n)
    v[rng.random(n) < 0.2] = 0.0
    r = rng.normal(0.0, 1.0, n) * (0.5 + v)
    r[v == 0.0] = 0.0
    return v.astype(np.float32).astype(np.float64), r.astype(np.float32).astype(np.float64)


def _batches(sizes: list[int], n: int) -> list[slice]:
    out, i, k = [], 0, 0
    while i < n:
        out.append(slice(i, min(n, i + sizes[k % len(sizes)])))
        i, k = out[-1].stop, k + 1
    return out


def _run_both(cfg: ASRNConfig, sizes: list[int], n: int, noise: js.NoiseParams, check_each=None):
    v, r = _stream(n)
    ref = ASRN(cfg, rng=np.random.default_rng(1))
    params = js.SchemeParams.from_config(replace(cfg, uniform_sigma=None))  # a condition here
    state = js.init(params)
    key = jax.random.key(3)
    out_ref, out_jax = [], []
    for b, sl in enumerate(_batches(sizes, n)):
        codes = np.asarray(js.phases(params, state, sl.stop - sl.start))
        out_ref.append(np.atleast_1d(ref(v[sl], r[sl])))
        state, r_used = js.apply(params, state, v[sl], r[sl], jax.random.fold_in(key, b), noise)
        out_jax.append(np.asarray(r_used))
        if check_each is not None:
            check_each(ref, state, codes)
    return v, r, np.concatenate(out_ref), np.concatenate(out_jax), ref, state


def _check_matches(ref: ASRN, state: js.SchemeState, codes: np.ndarray) -> None:
    assert bool(state.fitted) == ref.calibrated
    assert int(state.n_noised) == ref.noised
    if ref.calibrated:
        np.testing.assert_array_equal(np.asarray(state.edges), ref.edges.astype(np.float32))
        # N_b^2 = S_max^2 - S_b^2: compare the variances, whose float32 error scales with S_max^2.
        scale = float(np.max(ref.S)) ** 2
        np.testing.assert_allclose(np.asarray(state.noise) ** 2, ref.N**2, rtol=0, atol=1e-5 * scale + 1e-12)
        assert np.array_equal(np.asarray(state.noise) == 0, ref.N == 0)
    else:
        # The pairs recorded so far, in arrival order: the same ones.
        k = len(ref._v)
        np.testing.assert_array_equal(np.asarray(state.v_buf)[:k], np.float32(ref._v))
        np.testing.assert_array_equal(np.asarray(state.r_buf)[:k], np.float32(ref._r))


PERIODIC_MIN = dict(calibration=20, n_bins=4, wait=2, refit="periodic", period=22)
CASES = [  # batches of 9 straddle every boundary here; each (settings, size) is one compile
    pytest.param(dict(calibration=40, n_bins=4), [9], id="frozen"),
    pytest.param(dict(calibration=43, n_bins=5, wait=6), [9], id="frozen-wait-remainder"),
    pytest.param(dict(calibration=30, n_bins=3, wait=4, refit="periodic", period=45), [9], id="periodic"),
    # P = K + 2, the least: one noised reward per cycle, two or three cycles in each batch of 30.
    pytest.param(dict(PERIODIC_MIN), [30], id="periodic-min"),
]


@pytest.mark.parametrize(("kw", "sizes"), CASES)
def test_asrn_matches_the_reference_on_the_same_stream(kw, sizes):
    cfg, noise = ASRNConfig(**kw), js.noise_params("asrn")
    v, r, out_ref, out_jax, ref, state = _run_both(cfg, sizes, 300, noise, _check_matches)
    # Which rewards pass unchanged and which are noised: the same ones (N_b = 0 bins pass in both).
    changed_ref, changed_jax = out_ref != r, out_jax != np.float32(r)
    np.testing.assert_array_equal(changed_jax, changed_ref)
    assert changed_ref.sum() > 5
    np.testing.assert_allclose(float(js.rms(state)), ref.noise_rms, rtol=1e-4)


@pytest.mark.parametrize(("kw", "sizes"), CASES)
def test_uniform_matched_noises_exactly_the_apply_phase(kw, sizes):
    """With one sigma > 0 for every bin, a reward changes iff it is in the apply phase: the
    reference's ``uniform_sigma`` and :func:`phases` say which, one reward at a time."""
    cfg = ASRNConfig(**kw, uniform_sigma=0.7)
    codes_seen: list[np.ndarray] = []
    noise = js.noise_params("uniform-matched", sigma_matched=0.7)
    v, r, out_ref, out_jax, ref, state = _run_both(
        cfg, sizes, 300, noise, lambda ref, st, codes: codes_seen.append(codes)
    )
    apply_ref = out_ref != r
    np.testing.assert_array_equal(out_jax != np.float32(r), apply_ref)
    np.testing.assert_array_equal(np.concatenate(codes_seen) == js.APPLY, apply_ref)
    assert int(state.n_noised) == ref.noised == apply_ref.sum()
    np.testing.assert_allclose(float(js.rms(state)), 0.7, rtol=1e-6)


SMALL = js.SchemeParams(calibration=12, n_bins=3, wait=5)
"""Settings shared by several tests with batches of 40, so that one compile serves them."""


def test_the_calibration_boundary_and_the_wait_one_at_a_time_and_in_one_batch():
    params = SMALL
    W, K = params.wait, params.calibration
    noise = js.noise_params("uniform-matched", sigma_matched=1.0)
    v, r = _stream(40)
    expected = [js.WAIT] * W + [js.CALIBRATION] * K + [js.FIT] + [js.APPLY] * (40 - W - K - 1)
    state = js.init(params)
    np.testing.assert_array_equal(js.phases(params, state, 40), expected)
    one = []
    for i in range(40):
        state, out = js.apply(params, state, v[i : i + 1], r[i : i + 1], jax.random.key(i), noise)
        one.append(float(out[0]))
        assert bool(state.fitted) == (i >= W + K)  # fitted from the (W+K+1)-th reward on
    passed = np.float32(one) == np.float32(r)
    assert passed[: W + K + 1].all() and not passed[W + K + 1 :].any()  # exactly W + K + 1 pass
    # The recorded pairs are rewards W .. W+K-1: neither the wait nor the boundary reward.
    np.testing.assert_array_equal(np.asarray(state.v_buf), np.float32(v[W : W + K]))
    whole, out = js.apply(params, js.init(params), v, r, jax.random.key(0), noise)
    np.testing.assert_array_equal(np.asarray(out)[: W + K + 1], np.float32(r[: W + K + 1]))
    assert (np.asarray(out)[W + K + 1 :] != np.float32(r[W + K + 1 :])).all()
    np.testing.assert_array_equal(np.asarray(whole.edges), np.asarray(state.edges))
    assert int(whole.count) == int(state.count) == 40


def test_periodic_restart_records_afresh_and_counts_from_the_wait():
    params = js.SchemeParams(**PERIODIC_MIN)  # compiled already, for batches of 30
    W, K, P = params.wait, params.calibration, params.period
    cycle = [js.CALIBRATION] * K + [js.FIT] + [js.APPLY] * (P - K - 1)
    n = W + 4 * P  # = 90: three batches of 30
    np.testing.assert_array_equal(js.phases(params, js.init(params), n), [js.WAIT] * W + cycle * 4)
    v, r = _stream(n, seed=4)
    state = js.init(params)
    for b in range(3):
        state, _ = js.apply(params, state, v[30 * b : 30 * b + 30], r[30 * b : 30 * b + 30], jax.random.key(b),
                            js.noise_params("asrn"))
    assert int(state.count) == W and not bool(state.fitted)  # the next reward starts a calibration
    # The last fit is the fourth cycle's, on its own K pairs.
    start = W + 3 * P
    expected = fit_ref(v[start : start + K], r[start : start + K], 4).edges
    np.testing.assert_array_equal(np.asarray(state.edges), np.float32(expected))


def test_fit_by_hand_and_ties_in_arrival_order():
    # Sorted by v: 0.1 (r=1), 0.2 (r=3) | 0.3 (r=0), 0.4 (r=4) | 0.5 (r=5), 0.6 (r=5)
    edges, N = js.fit(jnp.float32([0.5, 0.1, 0.3, 0.2, 0.6, 0.4]), jnp.float32([5, 1, 0, 3, 5, 4]), 3)
    np.testing.assert_allclose(edges, [0.1, 0.3, 0.5], rtol=1e-7)
    np.testing.assert_allclose(N, [math.sqrt(3.0), 0.0, 2.0], rtol=1e-6)
    # Equal v keep arrival order (a stable sort): the first two zeros form bin 0.
    edges, N = js.fit(jnp.float32([0, 0, 0, 0, 1, 2]), jnp.float32([0, 0, 2, 0, 1, 3]), 3)
    np.testing.assert_array_equal(edges, [0, 0, 1])
    np.testing.assert_allclose(N, [1.0, 0.0, 0.0], atol=1e-6)  # S = (0, 1, 1)
    np.testing.assert_array_equal(js.bin_index(jnp.float32([0.0, 0.5, 1.0, 7.0]), edges), [1, 1, 2, 2])


def test_noise_draws_have_the_references_distribution():
    """Standardised noise ``(r' - r) / N_b`` of both implementations: mean 0, variance 1, and the
    same distribution (two-sample Kolmogorov-Smirnov); per bin, ``S_b^2 + N_b^2 = S_max^2``."""
    stats = pytest.importorskip("scipy.stats")
    K, n = 200, 20000
    cfg = ASRNConfig(calibration=K, n_bins=4)
    v, r = _stream(K + 1 + n, seed=7)
    ref = ASRN(cfg, rng=np.random.default_rng(5))
    out_ref = ref(v, r)
    params = js.SchemeParams.from_config(cfg)
    state, out_jax = js.apply(params, js.init(params), v, r, jax.random.key(5), js.noise_params("asrn"))
    tail = slice(K + 1, None)
    sd = ref.fitted.noise_std(v[tail])
    keep = sd > 0
    z_ref = (out_ref[tail] - r[tail])[keep] / sd[keep]
    z_jax = (np.asarray(out_jax, np.float64)[tail] - np.float32(r[tail]))[keep] / sd[keep]
    m = z_jax.size
    assert m > 10000
    for z in (z_ref, z_jax):
        assert abs(z.mean()) < 4.5 / math.sqrt(m)
        assert abs(z.var() - 1.0) < 4.5 * math.sqrt(2.0 / m)
    assert stats.ks_2samp(z_ref, z_jax).pvalue > 1e-3
    # Variance equalisation, bin by bin, on the noised rewards' variance about r.
    bins = ref.fitted.bin_index(v[tail])
    for b in np.unique(bins[keep]):
        added = (np.asarray(out_jax, np.float64)[tail] - np.float32(r[tail]))[bins == b]
        if added.size > 2000:
            assert abs(added.var() / ref.N[b] ** 2 - 1.0) < 4.5 * math.sqrt(2.0 / added.size)


def test_conditions_are_numbers_on_one_draw():
    """One key, one z: none adds nothing, a dose c scales asrn's noise by c, uniform-matched is
    sigma z in the apply phase only, the paper's uniform 0.1 z on every reward from the first."""
    params = SMALL
    n, passed = 40, SMALL.wait + SMALL.calibration + 1  # 18 rewards pass unchanged
    v, r = _stream(n, seed=2)
    r32 = np.float32(r)
    key = jax.random.key(9)

    def run(noise):
        state, out = js.apply(params, js.init(params), v, r, key, noise)
        return state, np.asarray(out) - r32

    z = np.asarray(jax.random.normal(key, (n,), jnp.float32))
    st_none, d_none = run(js.noise_params("none"))
    assert (d_none == 0).all() and int(st_none.n_noised) == n - passed and float(js.rms(st_none)) == 0.0
    st1, d1 = run(js.noise_params("asrn"))
    N_v = np.asarray(st1.noise)[np.asarray(js.bin_index(jnp.float32(v), st1.edges))]
    np.testing.assert_allclose(d1[passed:], N_v[passed:] * z[passed:], rtol=1e-5, atol=1e-5)
    assert (d1[:passed] == 0).all() and (d1[passed:] != 0).sum() > 10
    for c in (0.25, 2.0, 4.0):
        st_c, d_c = run(js.noise_params("asrn", amount=c))
        np.testing.assert_allclose(d_c, c * d1, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(float(js.rms(st_c)), c * float(js.rms(st1)), rtol=1e-5)
        st_u, d_u = run(js.noise_params("uniform-matched", amount=c, sigma_matched=1.5))
        np.testing.assert_allclose(d_u[passed:], c * 1.5 * z[passed:], rtol=1e-5, atol=1e-5)
        assert (d_u[:passed] == 0).all()
    st_p, d_p = run(js.noise_params("uniform"))
    np.testing.assert_allclose(d_p, 0.1 * z, rtol=1e-5, atol=1e-6)
    assert int(st_p.n_noised) == n and math.isclose(float(js.rms(st_p)), 0.1, rel_tol=1e-5)


@partial(jax.jit, static_argnums=0)
def _scan_run(params, noise, key, v, r):
    """A whole stream through lax.scan, one batch of 4 per step, under jit."""

    def body(state, x):
        t, vb, rb = x
        state, out = js.apply(params, state, vb, rb, jax.random.fold_in(key, t), noise)
        return state, out

    steps = v.shape[-1] // 4
    xs = (jnp.arange(steps), v.reshape(steps, 4), r.reshape(steps, 4))
    return jax.lax.scan(body, js.init(params), xs)


VMAP_PARAMS = js.SchemeParams(calibration=16, n_bins=4, wait=2, refit="periodic", period=30)


def test_vmapped_seeds_and_conditions_equal_each_alone():
    params = VMAP_PARAMS
    conds = [js.noise_params("none"), js.noise_params("asrn", 2.0), js.noise_params("uniform-matched", 1, 0.3)]
    seeds = [0, 1, 7]
    keys = split_streams(seed_keys(seeds)).noise
    v = jnp.float32(np.stack([_stream(120, seed=s)[0] for s in seeds]))
    r = jnp.float32(np.stack([_stream(120, seed=s)[1] for s in seeds]))
    run = _scan_run
    # seeds x conditions, two nested vmaps
    over_conds = jax.vmap(run, in_axes=(None, 0, None, None, None))
    both = jax.vmap(over_conds, in_axes=(None, None, 0, 0, 0))
    states, outs = both(params, js.stack_noise_params(conds), keys, v, r)
    states, outs, v, r = jax.tree.map(np.asarray, (states, outs, v, r))  # index on the host: no compiles
    assert outs.shape == (3, 3, 30, 4)
    for i in range(3):
        for j, cond in enumerate(conds):
            st, out = run(params, cond, keys[i], v[i], r[i])
            np.testing.assert_allclose(outs[i, j], out, rtol=1e-6, atol=1e-6)
            np.testing.assert_array_equal(outs[i, j] == r[i].reshape(30, 4), out == r[i].reshape(30, 4))
            for a, b in zip(jax.tree.leaves(states), jax.tree.leaves(st), strict=True):
                np.testing.assert_allclose(a[i, j], b, rtol=1e-6)
    # Under scan and vmap, the phases are still the reference's: the same rewards change.
    cfg = ASRNConfig(calibration=16, n_bins=4, wait=2, refit="periodic", period=30)
    for i in range(3):
        ref = ASRN(cfg, rng=np.random.default_rng(i))
        changed = np.concatenate([ref(v[i, b : b + 4].astype(np.float64), r[i, b : b + 4].astype(np.float64))
                                  for b in range(0, 120, 4)]) != r[i]
        np.testing.assert_array_equal(outs[i, 1].reshape(-1) != r[i], changed)
        np.testing.assert_array_equal(outs[i, 0].reshape(-1), r[i])  # none: nothing added


def test_same_seed_same_numbers_and_other_seeds_others():
    params = VMAP_PARAMS  # compiled already by the vmap test
    v, r = (jnp.float32(x) for x in _stream(120, seed=1))
    noise = js.noise_params("asrn")
    a = _scan_run(params, noise, seed_keys(3), v, r)
    b = _scan_run(params, noise, seed_keys(3), v, r)
    c = _scan_run(params, noise, seed_keys(4), v, r)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[1], c[1])


def test_the_fit_runs_only_in_the_call_that_reaches_the_boundary(monkeypatch):
    """Under vmap and scan the sort of the K pairs must not run on every call (a plain lax.cond
    on a per-seed predicate would): count its executions with a host callback."""
    calls = []
    real_fit = js.fit

    def counted_fit(v, r, n_bins):
        jax.debug.callback(lambda: calls.append(1))
        return real_fit(v, r, n_bins)

    monkeypatch.setattr(js, "fit", counted_fit)
    keys = split_streams(seed_keys(np.arange(5))).noise
    v = jnp.abs(jax.random.normal(jax.random.key(0), (5, 200)))
    run = jax.jit(jax.vmap(_scan_run.__wrapped__, in_axes=(None, None, 0, 0, 0)), static_argnums=0)
    periodic = js.SchemeParams(calibration=19, n_bins=3, refit="periodic", period=60)  # a fresh trace
    states, _ = run(periodic, js.noise_params("asrn"), keys, v, v)
    jax.block_until_ready(states)
    assert bool(states.fitted.all())
    assert len(calls) == 4  # the 20th, 80th, 140th and 200th rewards: one sort for all five seeds


def _loop_body_copies_of_the_buffer(params: js.SchemeParams, n: int) -> int:
    """Copies of the seeds' f32[3, K] buffers inside the compiled scan's loop body."""

    def run(state, keys, v):
        def body(state, t):
            ks = jax.vmap(lambda k: jax.random.fold_in(k, t))(keys)
            step = jax.vmap(lambda s, vb, k: js.apply(params, s, vb, vb, k, js.noise_params("asrn")))
            state, out = step(state, v, ks)
            return state, out.sum()

        return jax.lax.scan(body, state, jnp.arange(5))

    state = jax.vmap(lambda _: js.init(params))(jnp.arange(3))
    hlo = jax.jit(run).lower(state, jax.random.split(jax.random.key(0), 3), jnp.ones((3, n))).compile().as_text()
    bodies = set(re.findall(r"\bwhile\(.*?body=%?([\w.\-]+)", hlo))
    assert bodies, "no while loop found in the compiled scan"
    lines: dict[str, list[str]] = {}
    name = ""
    for line in hlo.splitlines():
        if line and not line.startswith(" ") and line.rstrip().endswith("{"):
            name = (line.split(" ")[1] if line.startswith("ENTRY") else line.split(" ")[0]).lstrip("%")
            lines[name] = []
        elif name:
            lines[name].append(line)
    K = params.calibration
    return sum(bool(re.search(rf"f32\[3,{K}\]\S* copy\(", line)) for b in bodies for line in lines.get(b, []))


def test_the_buffer_is_updated_in_place_in_a_loop():
    """A copy of K floats per seed and call would cost more than a learner's whole step at the
    consultant's K (tens of thousands): the compiled loop body must not copy the buffers. The
    control, a periodic setting with calls longer than P - K (one fit per cycle, on a copy),
    shows that the check sees copies where there are some."""
    K = 1031  # frozen takes the same path as this periodic one, with one cycle
    assert _loop_body_copies_of_the_buffer(js.SchemeParams(calibration=K, refit="periodic", period=K + 50), 8) == 0
    assert _loop_body_copies_of_the_buffer(js.SchemeParams(calibration=K, refit="periodic", period=K + 2), 8) > 0


def test_apply_under_grad_is_a_constant():
    state = js.init(SMALL)

    def loss(w):
        td = w * jnp.linspace(0.1, 4.0, 40)
        _, r_used = js.apply(SMALL, state, jnp.abs(td), td, jax.random.key(0), js.noise_params("asrn"))
        return jnp.sum(r_used) + w

    assert float(jax.grad(loss)(1.5)) == 1.0


def test_invalid_rewards_or_updates_give_nan_not_noise():
    v, r = (np.float32(x) for x in _stream(40, seed=3))
    v[[1, 2, 4]] = [-1.0, np.nan, np.inf]
    r[3] = np.inf
    _, out = js.apply(SMALL, js.init(SMALL), v, r, jax.random.key(0), js.noise_params("none"))
    np.testing.assert_array_equal(np.flatnonzero(np.isnan(out)), [1, 2, 3, 4])
    empty = jnp.zeros(0)
    state, out = js.apply(SMALL, js.init(SMALL), empty, empty, jax.random.key(0), js.noise_params("asrn"))
    assert out.shape == (0,) and int(state.count) == 0
    with pytest.raises(ValueError, match="1-D arrays of one length"):
        js.apply(SMALL, js.init(SMALL), jnp.zeros(3), jnp.zeros(4), jax.random.key(0), js.noise_params("none"))


def test_rms_and_pooled_rms():
    params = js.SchemeParams(calibration=4, n_bins=2)
    assert math.isnan(float(js.rms(js.init(params))))
    states = js.SchemeState(*[jnp.stack([a, a]) for a in js.init(params)])
    states = states._replace(n_noised=jnp.int32([2, 6]), noise_sq_sum=jnp.float32([8.0, 24.0]))
    np.testing.assert_allclose(js.rms(states), [2.0, 2.0])
    np.testing.assert_allclose(js.pooled_rms(states), 2.0)


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        (dict(calibration=5, n_bins=10), "calibration must be an integer >= 10"),
        (dict(calibration=10, n_bins=0), "n_bins must be an integer >= 1"),
        (dict(calibration=1000.0), "calibration must be an integer"),
        (dict(wait=-1), "wait must be an integer >= 0"),
        (dict(refit="window"), "refit must be one of 'frozen', 'periodic'"),
        (dict(refit="periodic"), "refit='periodic' needs period"),
        (dict(calibration=20, refit="periodic", period=21), "period must be an integer >= 22"),
        (dict(period=2000), "period applies to refit='periodic' only"),
        (dict(calibration=2**30, refit="periodic", period=2**30 + 2), "int32 counters"),
    ],
)
def test_bad_scheme_settings_are_refused(kw, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        js.SchemeParams(**kw)


def test_scheme_params_are_static_and_built_from_the_numpy_config():
    a = js.SchemeParams(calibration=30, n_bins=3)
    assert a == js.SchemeParams.from_config(ASRNConfig(calibration=30, n_bins=3)) and hash(a) == hash(
        js.SchemeParams(calibration=30, n_bins=3)
    )
    with pytest.raises(TypeError):
        js.SchemeParams(30, 3)  # keyword-only: the numpy config's order is no guide here
    with pytest.raises(ValueError, match="quantile only"):
        js.SchemeParams.from_config(ASRNConfig(calibration=30, n_bins=3, binning="uniform"))
    with pytest.raises(ValueError, match="uniform-matched"):
        js.SchemeParams.from_config(ASRNConfig(calibration=30, n_bins=3, uniform_sigma=0.5))


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("asrn-matched",), "condition must be one of"),
        (("asrn", -1.0), "amount must be a .*real number"),
        (("asrn", math.nan), "amount must be a .*real number"),
        (("asrn", math.inf), "amount must be a .*real number"),
        (("uniform-matched",), "needs sigma_matched"),
        (("uniform-matched", 1.0, -0.1), "sigma_matched must be a .*real number"),
        (("uniform-matched", 1.0, math.inf), "sigma_matched must be a .*real number"),
    ],
)
def test_bad_conditions_are_refused(args, message):
    with pytest.raises(ValueError, match=message):
        js.noise_params(*args)


def test_noise_params_values_and_stacking():
    # (asrn_scale, uniform_sigma, always_sigma, inverted, marked_only)
    assert js.noise_params("none") == (0, 0, 0, 0, 0)
    assert js.noise_params("asrn", 0.5) == (0.5, 0, 0, 0, 0)
    assert js.noise_params("uniform-matched", 2.0, sigma_matched=0.25) == (0, 0.5, 0, 0, 0)
    assert js.noise_params("uniform") == (0, 0, np.float32(0.1), 0, 0)
    stacked = js.stack_noise_params([js.noise_params("none"), js.noise_params("asrn", 4.0)])
    assert len(stacked) == 5 and all(leaf.dtype == np.float32 and leaf.shape == (2,) for leaf in stacked)
    with pytest.raises(ValueError, match="at least one"):
        js.stack_noise_params([])
