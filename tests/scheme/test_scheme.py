"""The ASRN scheme: hand-worked reference values, properties, determinism, bad input, persistence."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from asrn.scheme import (
    ASRN,
    ASRNBatch,
    ASRNConfig,
    ASRNFit,
    UniformNoise,
    bin_index,
    fit,
    noise_std,
    noised_rewards,
)

# --------------------------------------------------------------------------------------------
# Reference values worked out by hand
# --------------------------------------------------------------------------------------------


def test_quantile_fit_by_hand():
    # Sorted by v: 0.1 (r=1), 0.2 (r=3) | 0.3 (r=0), 0.4 (r=4) | 0.5 (r=5), 0.6 (r=5)
    v = [0.5, 0.1, 0.3, 0.2, 0.6, 0.4]
    r = [5.0, 1.0, 0.0, 3.0, 5.0, 4.0]
    f = fit(v, r, n_bins=3)
    np.testing.assert_allclose(f.edges, [0.1, 0.3, 0.5])
    np.testing.assert_allclose(f.S, [1.0, 2.0, 0.0])  # ddof 0: std([1, 3]) = 1, std([0, 4]) = 2
    np.testing.assert_allclose(f.S_max, 2.0)
    np.testing.assert_allclose(f.N, [np.sqrt(3.0), 0.0, 2.0])


def test_quantile_fit_drops_the_remainder():
    # K = 7, B = 3: step 2, so the largest-v sample (v = 9, r = 100) is dropped.
    v = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 9.0]
    r = [0.0, 2.0, 0.0, 0.0, 1.0, 3.0, 100.0]
    f = fit(v, r, n_bins=3)
    np.testing.assert_allclose(f.edges, [1.0, 3.0, 5.0])
    np.testing.assert_allclose(f.S, [1.0, 0.0, 1.0])
    np.testing.assert_allclose(f.N, [0.0, 1.0, 0.0])


def test_ties_at_zero_land_in_the_last_equal_bin():
    # A deterministic arm gives v = 0 again and again: two bins with edge 0.
    v = [0.0, 0.0, 0.0, 0.0, 1.0, 2.0]
    r = [0.0, 0.0, 0.0, 0.0, 1.0, 3.0]
    f = fit(v, r, n_bins=3)
    np.testing.assert_allclose(f.edges, [0.0, 0.0, 1.0])
    np.testing.assert_allclose(f.S, [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(bin_index([0.0, 0.5, 1.0, 7.0], f.edges), [1, 1, 2, 2])
    np.testing.assert_allclose(noise_std([0.0, 3.0], f), [1.0, 0.0])


def test_bin_rule_below_every_edge_is_bin_zero_and_top_is_open():
    edges = np.array([0.1, 0.3, 0.5])
    np.testing.assert_array_equal(bin_index([0.0, 0.1, 0.29, 0.3, 0.5, 1e9], edges), [0, 0, 0, 1, 2, 2])


def test_bin_rule_batched_matches_per_row():
    rng = np.random.default_rng(1)
    edges = np.sort(rng.random((5, 4)), axis=1)
    v = rng.random(5)
    expected = [bin_index(v[i], edges[i]) for i in range(5)]
    np.testing.assert_array_equal(bin_index(v, edges), expected)


def test_uniform_fit_by_hand():
    # Range [0, 4], 2 bins: edges 0 and 2. Bin 0: v in {0, 1} (r 1, 3); bin 1: v in {2, 4} (r 5, 5).
    v = [0.0, 1.0, 2.0, 4.0]
    r = [1.0, 3.0, 5.0, 5.0]
    f = fit(v, r, n_bins=2, binning="uniform")
    np.testing.assert_allclose(f.edges, [0.0, 2.0])
    np.testing.assert_allclose(f.S, [1.0, 0.0])
    np.testing.assert_allclose(f.N, [0.0, 1.0])


def test_uniform_fit_empty_bin_gets_full_noise():
    v = [0.0, 0.0, 3.0]
    r = [0.0, 2.0, 7.0]
    f = fit(v, r, n_bins=3, binning="uniform")  # edges 0, 1, 2: bin 1 is empty
    np.testing.assert_allclose(f.edges, [0.0, 1.0, 2.0])
    np.testing.assert_allclose(f.S, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(f.N, [0.0, 1.0, 1.0])


def test_batched_fit_equals_per_agent_fit():
    rng = np.random.default_rng(2)
    v = np.abs(rng.standard_normal((4, 53)))
    r = rng.standard_normal((4, 53)) * 3
    for binning in ("quantile", "uniform"):
        batched = fit(v, r, n_bins=5, binning=binning)
        for i in range(4):
            single = fit(v[i], r[i], n_bins=5, binning=binning)
            np.testing.assert_allclose(batched.edges[i], single.edges)
            np.testing.assert_allclose(batched.S[i], single.S)
            np.testing.assert_allclose(batched.N[i], single.N)


# --------------------------------------------------------------------------------------------
# Properties
# --------------------------------------------------------------------------------------------

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
magnitudes = st.floats(0, 1e3, allow_nan=False, allow_infinity=False)


@st.composite
def calibration(draw):
    n_bins = draw(st.integers(1, 8))
    k = draw(st.integers(n_bins, 60))
    v = draw(hnp.arrays(np.float64, k, elements=magnitudes))
    r = draw(hnp.arrays(np.float64, k, elements=finite))
    binning = draw(st.sampled_from(["quantile", "uniform"]))
    return v, r, n_bins, binning


@given(calibration())
@settings(max_examples=200, deadline=None)
def test_variance_is_equalised_in_every_bin(case):
    v, r, n_bins, binning = case
    f = fit(v, r, n_bins, binning)
    s_max = f.S.max()
    np.testing.assert_allclose(f.S**2 + f.N**2, s_max**2, rtol=1e-9, atol=1e-9 * max(1.0, s_max**2))
    assert np.all(f.N >= 0)
    assert np.all(np.diff(f.edges) >= 0)
    # zero noise where the bin is the noisiest
    assert np.all(f.N[f.S == s_max] == 0)


@given(calibration(), st.integers(0, 2**32 - 1))
@settings(max_examples=50, deadline=None)
def test_noise_is_symmetric(case, seed):
    """E[r' | r] = r: over n draws the mean noise lies within 5 standard errors of 0."""
    v, r, n_bins, binning = case
    f = fit(v, r, n_bins, binning)
    n = 4000
    v_apply = np.full(n, v[0])
    raw = np.full(n, 1.5)
    noised = noised_rewards(raw, v_apply, f, np.random.default_rng(seed))
    scale = noise_std(v[0], f)
    bound = 5 * scale / np.sqrt(n)
    assert abs(noised.mean() - 1.5) <= bound + 1e-12


def test_noised_rewards_match_the_bin_noise_level():
    f = fit([0.0, 0.0, 1.0, 1.0], [0.0, 0.0, -2.0, 2.0], n_bins=2)  # S = [0, 2], N = [2, 0]
    rng = np.random.default_rng(0)
    low = noised_rewards(np.zeros(20000), np.zeros(20000), f, rng)
    high = noised_rewards(np.zeros(10), np.ones(10), f, rng)
    assert abs(low.std() - 2.0) < 0.05
    np.testing.assert_array_equal(high, 0.0)


# --------------------------------------------------------------------------------------------
# The stateful scheme
# --------------------------------------------------------------------------------------------


def test_phases_wait_calibrate_apply():
    scheme = ASRN(ASRNConfig(calibration=4, n_bins=2, wait=2), rng=0)
    assert scheme.phase == "wait"
    assert scheme(0.9, 5.0) == 5.0 and scheme(0.9, -5.0) == -5.0  # not recorded
    assert scheme.phase == "calibration"
    with pytest.raises(ValueError, match="not calibrated yet: 5 more"):
        _ = scheme.fitted
    for v, r in [(0.0, 0.0), (0.0, 0.0), (1.0, -1.0), (1.0, 1.0)]:
        assert scheme(v, r) == r
    assert scheme.phase == "calibration" and not scheme.calibrated  # the fit comes with the next reward
    assert scheme(0.0, 7.0) == 7.0  # the reward at which the fit happens passes unchanged
    assert scheme.phase == "apply" and scheme.calibrated
    np.testing.assert_allclose(scheme.edges, [0.0, 1.0])
    np.testing.assert_allclose(scheme.S, [0.0, 1.0])
    np.testing.assert_allclose(scheme.N, [1.0, 0.0])
    assert scheme(1.0, 3.0) == 3.0  # noisiest bin: no noise
    assert scheme(0.0, 3.0) != 3.0


@pytest.mark.parametrize("wait", [0, 3])
def test_exactly_wait_plus_k_plus_one_rewards_pass_unchanged(wait):
    # Counted by hand: wait W, calibration K = 6; rewards 0 .. W+K-1 are wait and calibration,
    # reward W+K is the one at which the fit happens (unchanged), reward W+K+1 is the first noised.
    k = 6
    cfg = ASRNConfig(calibration=k, n_bins=2, wait=wait)
    v = np.array([0.0] * (wait + 3) + [1.0] * 3 + [0.0] * 10)  # bin 0 gets the v = 0 pairs
    r = np.array([0.0] * (wait + 3) + [-1.0, 1.0, -1.0] + [5.0] * 10)  # bin 0: S = 0, so N_0 > 0
    one = ASRN(cfg, rng=1)
    for out in ([one(v[i], r[i]) for i in range(len(r))], ASRN(cfg, rng=1)(v, r)):
        assert np.flatnonzero(np.asarray(out) != r)[0] == wait + k + 1
    batch = ASRNBatch(1, cfg, np.random.default_rng(1))
    out = np.array([batch(v[i : i + 1], r[i : i + 1])[0] for i in range(len(r))])
    assert np.flatnonzero(out != r)[0] == wait + k + 1


def test_frozen_noise_equals_calling_the_scheme():
    cfg = ASRNConfig(calibration=10, n_bins=2)
    rng = np.random.default_rng(2)
    v, r = np.abs(rng.standard_normal(40)), rng.standard_normal(40)
    a, b = ASRN(cfg, rng=3), ASRN(cfg, rng=3)
    a(v[:11], r[:11])
    b(v[:11], r[:11])
    assert a.calibrated and b.calibrated
    np.testing.assert_array_equal(a(v[11:], r[11:]), r[11:] + b.frozen_noise(v[11:]))
    assert a.seen == b.seen == 40 and a.noised == b.noised == 29
    assert a.noise_var_sum == pytest.approx(b.noise_var_sum)
    assert a.noise_rms == pytest.approx(np.sqrt(np.mean(noise_std(v[11:], a.fitted) ** 2)))
    with pytest.raises(ValueError, match="finite numbers >= 0"):
        b.frozen_noise(np.array([0.1, -1.0]))
    with pytest.raises(ValueError, match="finite numbers >= 0"):
        b.frozen_noise(np.array([np.nan]))
    with pytest.raises(ValueError, match="calibrated"):
        ASRN(cfg, rng=0).frozen_noise(v)


def test_uniform_sigma_control_noises_every_bin_alike():
    cfg = ASRNConfig(calibration=10, n_bins=2, uniform_sigma=0.7)
    scheme = ASRN(cfg, rng=0)
    scheme(np.linspace(0, 1, 11), np.linspace(-1, 1, 11))
    np.testing.assert_array_equal(scheme.N, [0.7, 0.7])
    scheme(np.array([0.0, 1.0]), np.array([0.0, 0.0]))
    assert scheme.noise_rms == pytest.approx(0.7)


def test_batch_straddling_phases_equals_one_at_a_time():
    rng = np.random.default_rng(5)
    v = np.abs(rng.standard_normal(50))
    r = rng.standard_normal(50)
    cfg = ASRNConfig(calibration=12, n_bins=3, wait=5)
    one = ASRN(cfg, rng=7)
    singles = np.array([one(v[i], r[i]) for i in range(50)])
    many = ASRN(cfg, rng=7)
    batch = np.concatenate([many(v[:3], r[:3]), many(v[3:30], r[3:30]), many(v[30:], r[30:])])
    np.testing.assert_array_equal(singles, batch)
    np.testing.assert_array_equal(singles[:17], r[:17])


def test_batch_of_instances_equals_independent_instances():
    rng = np.random.default_rng(3)
    v = np.abs(rng.standard_normal((30, 1)))
    r = rng.standard_normal((30, 1))
    cfg = ASRNConfig(calibration=10, n_bins=2, wait=3)
    lockstep = ASRNBatch(1, cfg, np.random.default_rng(11))
    single = ASRN(cfg, rng=np.random.default_rng(11))
    for t in range(30):
        np.testing.assert_array_equal(lockstep(v[t], r[t]), single(v[t], r[t]))


def test_window_refit_follows_a_changing_environment():
    cfg = ASRNConfig(calibration=100, n_bins=2, refit="window", window=100, refit_interval=50)
    scheme = ASRN(cfg, rng=0)
    rng = np.random.default_rng(0)
    # Phase 1: low-v rewards noisy, high-v ones deterministic.
    v1 = np.r_[np.zeros(50), np.ones(50)]
    r1 = np.r_[rng.standard_normal(50) * 2, np.zeros(50)]
    scheme(v1, r1)
    assert not scheme.calibrated
    scheme(0.0, 0.0)  # the fit happens at the next reward
    assert scheme.N[0] == 0 and scheme.N[1] > 1
    # Phase 2: the reverse. After a full window the fit has followed.
    for _ in range(3):
        scheme(np.r_[np.zeros(50), np.ones(50)], np.r_[np.zeros(50), rng.standard_normal(50) * 2])
    assert scheme.N[1] == 0 and scheme.N[0] > 1


def test_frozen_fit_never_changes():
    scheme = ASRN(ASRNConfig(calibration=10, n_bins=2), rng=0)
    scheme(np.arange(11.0), np.arange(11.0))
    before = scheme.fitted
    scheme(np.arange(100.0), np.zeros(100))
    assert scheme.fitted is before


def test_uniform_noise_baseline():
    base = UniformNoise(0.1, rng=np.random.default_rng(0))
    out = base(None, np.zeros(50000))
    assert abs(out.std() - 0.1) < 0.002 and abs(out.mean()) < 0.002
    assert isinstance(UniformNoise(0.0, rng=1)(0.0, 2.0), float)


# --------------------------------------------------------------------------------------------
# Determinism and persistence
# --------------------------------------------------------------------------------------------


def _feed(scheme: ASRN, seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return scheme(np.abs(rng.standard_normal(n)), rng.standard_normal(n))


def test_same_seed_same_noise():
    cfg = ASRNConfig(calibration=20, n_bins=4)
    np.testing.assert_array_equal(_feed(ASRN(cfg, rng=3), 1, 200), _feed(ASRN(cfg, rng=3), 1, 200))
    assert not np.array_equal(_feed(ASRN(cfg, rng=3), 1, 200), _feed(ASRN(cfg, rng=4), 1, 200))


@pytest.mark.parametrize("split", [5, 20, 60])  # in calibration, at its end, while applying
def test_save_load_round_trip_continues_identically(tmp_path, split):
    cfg = ASRNConfig(calibration=20, n_bins=4, refit="window", refit_interval=15)
    rng = np.random.default_rng(9)
    v, r = np.abs(rng.standard_normal(100)), rng.standard_normal(100)
    whole = ASRN(cfg, rng=1)
    expected = whole(v, r)
    first = ASRN(cfg, rng=1)
    head = first(v[:split], r[:split])
    first.save(tmp_path / "asrn.json")
    again = ASRN.load(tmp_path / "asrn.json")
    tail = again(v[split:], r[split:])
    np.testing.assert_array_equal(np.concatenate([head, tail]), expected)
    assert again.config == cfg


def test_state_file_truncated_or_wrong_version(tmp_path):
    scheme = ASRN(ASRNConfig(calibration=10, n_bins=2), rng=0)
    scheme(np.arange(12.0), np.arange(12.0))
    path = tmp_path / "s.json"
    scheme.save(path)
    text = path.read_text()
    path.write_text(text[: len(text) // 2])
    with pytest.raises(ValueError, match="truncated or not valid JSON"):
        ASRN.load(path)
    state = json.loads(text)
    state["version"] = 99
    path.write_text(json.dumps(state))
    with pytest.raises(ValueError, match="version 99"):
        ASRN.load(path)
    del state["version"]
    state["format"] = "something-else"
    path.write_text(json.dumps(state))
    with pytest.raises(ValueError, match="not an ASRN state"):
        ASRN.load(path)
    state = json.loads(text)
    del state["fit"]
    with pytest.raises(ValueError, match="incomplete or malformed"):
        ASRN.from_state_dict(state)


def test_fit_round_trips_through_plain_data():
    f = fit([0.5, 0.1, 0.3, 0.2], [1.0, 2.0, 0.0, 4.0], n_bins=2)
    g = ASRNFit.from_dict(json.loads(json.dumps(f.to_dict())))
    np.testing.assert_array_equal(g.edges, f.edges)
    np.testing.assert_array_equal(g.N, f.N)


# --------------------------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"calibration": 5, "n_bins": 10}, "calibration must be an integer >= 10"),
        ({"calibration": -1}, "calibration must be an integer"),
        ({"calibration": 10.5}, "calibration must be an integer"),
        ({"n_bins": 0}, "n_bins must be an integer >= 1"),
        ({"wait": -3}, "wait must be an integer >= 0"),
        ({"binning": "log"}, "binning must be one of 'quantile', 'uniform'"),
        ({"refit": "always"}, "refit must be one of"),
        ({"window": 1, "n_bins": 2, "calibration": 4}, "window must be an integer >= 2"),
    ],
)
def test_bad_config(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ASRNConfig(**kwargs)


def test_fit_rejects_bad_input():
    with pytest.raises(ValueError, match=r"calibration length K must be >= n_bins \(10\).*K = 3"):
        fit([0.1, 0.2, 0.3], [1, 2, 3], n_bins=10)
    with pytest.raises(ValueError, match="r \\(rewards\\) must be finite"):
        fit([0.1, 0.2], [np.nan, 1.0], n_bins=1)
    with pytest.raises(ValueError, match="v \\(update magnitudes\\) must be finite"):
        fit([np.inf, 0.2], [0.0, 1.0], n_bins=1)
    with pytest.raises(ValueError, match="must be >= 0"):
        fit([-0.1, 0.2], [0.0, 1.0], n_bins=1)
    with pytest.raises(ValueError, match="same shape"):
        fit([0.1, 0.2], [0.0], n_bins=1)


def test_stateful_scheme_rejects_non_finite_input():
    scheme = ASRN(ASRNConfig(calibration=10, n_bins=2), rng=0)
    with pytest.raises(ValueError, match="must be finite"):
        scheme(0.1, float("nan"))
    with pytest.raises(ValueError, match="must be finite"):
        scheme(float("inf"), 1.0)
    with pytest.raises(ValueError, match="must be >= 0"):
        scheme(-1.0, 1.0)
    assert scheme.seen == 0  # refused input is not recorded


def test_negative_sigma_refused():
    with pytest.raises(ValueError, match=r"sigma must be a finite real number >= 0, got -0.1"):
        UniformNoise(-0.1)
