"""The compiled simulator against the reference learner.

The fast simulator draws from its own per-agent streams, so it cannot match numpy's draws. It is
checked in three ways:

- exactly, where no randomness enters (epsilon = 0 and noiseless arms) and for the ASRN fit;
- in distribution, against :func:`run_tabular`: final fraction preferring right (two-proportion
  z-test) and mean final Q (Welch z-test), each with |z| < 4 (a false alarm once in ~16000 seeds;
  the seeds are fixed, so the test is deterministic);
- for determinism: the same numbers with one thread or two, and for a grid run in chunks.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest
from scipy import stats

from asrn.envs.bandit import BanditArms
from asrn.learners.fast import fast_fit, fast_normals, simulate
from asrn.learners.tabular import TabularConfig, TabularQAgent, run_tabular
from asrn.scheme import ASRNConfig, fit

FIG2_ARMS = BanditArms(0.0, 0.0, 1.0, 10.0)
Z_BOUND = 4.0


def _two_proportion_z(k1: int, n1: int, k2: int, n2: int) -> float:
    p = (k1 + k2) / (n1 + n2)
    se = np.sqrt(p * (1 - p) * (1 / n1 + 1 / n2))
    return 0.0 if se == 0 else (k1 / n1 - k2 / n2) / se


def _welch_z(a: np.ndarray, b: np.ndarray) -> float:
    se = np.sqrt(a.var(ddof=1) / a.size + b.var(ddof=1) / b.size)
    return 0.0 if se == 0 else (a.mean() - b.mean()) / se


# -- the fit -------------------------------------------------------------------------------------


@pytest.mark.parametrize("binning", ["quantile", "uniform"])
@pytest.mark.parametrize("K,B", [(100, 10), (107, 10), (23, 4), (10, 10)])
def test_fit_equals_scheme_fit(binning, K, B):
    rng = np.random.default_rng(K * B)
    # Coarse v gives many ties: only a stable sort keeps the reference's bin membership.
    v = np.round(rng.exponential(1.0, size=(50, K)), 1)
    v[:5] = 0.0  # all-equal v: every edge equal, the degenerate case of a deterministic arm
    r = rng.normal(0.0, 3.0, size=(50, K)) + (v > 0.5) * rng.normal(0.0, 5.0, size=(50, K))
    expected = fit(v, r, B, binning)
    edges, S, N = fast_fit(v, r, B, binning)
    np.testing.assert_array_equal(edges, expected.edges)
    np.testing.assert_allclose(S, expected.S, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(N, expected.N, rtol=1e-9, atol=1e-9)


def test_bin_rule_equals_scheme_bin_index():
    from asrn._scheme_kernels import bin_of as _bin_of
    from asrn.scheme import bin_index

    # Equal edges (a deterministic arm's v = 0 repeated): v lands in the last of them.
    edges = np.array([0.0, 0.0, 0.0, 0.5, 1.0, 1.0, 2.0])
    for v in [0.0, 1e-12, 0.49, 0.5, 0.99, 1.0, 1.5, 2.0, 7.0]:
        assert _bin_of(v, edges, edges.size) == int(bin_index(v, edges)), v
    assert _bin_of(0.0, edges, edges.size) == 2 and _bin_of(1.0, edges, edges.size) == 5
    assert _bin_of(-1.0, np.array([0.0, 1.0]), 2) == 0


def test_fit_quantile_by_hand():
    # Sorted v: 0 0 1 1 2 | 3 (dropped): bins of 2; ties keep arrival order (stable sort).
    v = np.array([1.0, 0.0, 2.0, 0.0, 1.0, 3.0])
    r = np.array([4.0, 1.0, 0.0, 3.0, 2.0, 9.0])
    edges, S, N = fast_fit(v, r, n_bins=2)
    # Bin 0: v sorted 0 (r 1), 0 (r 3), 1 (r 4); step = 3: bin 0 = r 1, 3, 4 / bin 1 = r 2, 0, 9.
    np.testing.assert_array_equal(edges[0], [0.0, 1.0])
    np.testing.assert_allclose(S[0], [np.std([1, 3, 4]), np.std([2, 0, 9])])


# -- the normal sampler ----------------------------------------------------------------------------


def test_ziggurat_normals_are_standard_normal():
    z = fast_normals(seed=3, n_streams=20, n_draws=50_000).ravel()
    assert stats.kstest(z, "norm").pvalue > 1e-3
    # The tail beyond R = 3.654 goes through its own sampler: its mass must be right too.
    tail = np.mean(np.abs(z) > 3.6541528853610088)
    expected = 2 * stats.norm.sf(3.6541528853610088)
    assert abs(tail - expected) < Z_BOUND * np.sqrt(expected / z.size)
    assert abs(z.mean()) < Z_BOUND / np.sqrt(z.size)


def test_streams_differ_between_agents_and_seeds():
    a = fast_normals(seed=0, n_streams=3, n_draws=5)
    b = fast_normals(seed=1, n_streams=3, n_draws=5)
    assert len({tuple(row) for row in np.vstack([a, b])}) == 6


# -- exact agreement where nothing is random -------------------------------------------------------


@pytest.mark.parametrize("bootstrap", ["self", "max"])
@pytest.mark.parametrize("init", ["optimal", "zeros"])
@pytest.mark.parametrize("with_asrn", [False, True])
def test_deterministic_case_matches_reference_exactly(bootstrap, init, with_asrn):
    config = TabularConfig(alpha=0.3, gamma=0.8, epsilon=0.0, bootstrap=bootstrap, init=init)
    arms = BanditArms(0.5, 0.0, -0.2, 0.0)
    asrn = ASRNConfig(calibration=10, n_bins=5, wait=3) if with_asrn else None
    ref = run_tabular(config, arms, 1, 60, seed=0, asrn=asrn, record=("reward", "prefers_right", "loss", "q"))
    fast = simulate(config, arms, 4, 60, seed=5, asrn=asrn, record="trace")
    agent = TabularQAgent(config, arms, seed=1, asrn=asrn)
    per_step = [agent.pull() for _ in range(60)]
    for i in range(4):
        np.testing.assert_allclose(fast.q[:, i], ref.q[:, 0], rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(fast.loss[:, i], ref.loss[:, 0], rtol=1e-14, atol=1e-14)
        np.testing.assert_array_equal(fast.prefers_right[:, i], ref.prefers_right[:, 0])
        np.testing.assert_array_equal(fast.reward[:, i], ref.reward[:, 0])
    np.testing.assert_allclose(fast.q[:, 0], np.array([p["q"] for p in per_step]), rtol=1e-14, atol=1e-14)
    np.testing.assert_array_equal(fast.prefers_right[:, 0], [p["prefers_right"] for p in per_step])


def test_tie_goes_left_and_epsilon_decays_before_the_pull():
    # Zeros: a tie, so greedy goes left. epsilon 1 decayed by 0 before the first pull = 0: no exploration.
    config = TabularConfig(epsilon=1.0, epsilon_decay=0.0, init="zeros")
    run = simulate(config, BanditArms(1.0, 0.0, 5.0, 0.0), 3, 5, record="trace")
    assert not run.prefers_right.any()
    np.testing.assert_allclose(run.q[-1, :, 1], 0.0)
    assert np.all(run.q[-1, :, 0] > 0)


# -- agreement in distribution -------------------------------------------------------------------


@pytest.mark.parametrize(
    "asrn",
    [None, ASRNConfig(calibration=150), ASRNConfig(calibration=120, n_bins=6, binning="uniform", wait=30)],
    ids=["plain", "asrn", "asrn-uniform-wait"],
)
def test_matches_run_tabular_in_distribution(asrn):
    n_agents, n_pulls = 3000, 1500
    config = TabularConfig(alpha=0.1, gamma=0.9, epsilon=1.0, epsilon_decay=0.995)
    arms = BanditArms(0.0, 0.5, 1.0, 8.0)
    ref = run_tabular(config, arms, n_agents, n_pulls, seed=11, asrn=asrn, record=("prefers_right", "loss"))
    fast = simulate(config, arms, n_agents, n_pulls, seed=12, asrn=asrn, record="summary")
    k_ref, k_fast = int(ref.final_prefers_right.sum()), int(fast.final_prefers_right.sum())
    assert 0.05 < k_ref / n_agents < 0.95, "the case must be far from 0 and 1 to be a test"
    assert abs(_two_proportion_z(k_ref, n_agents, k_fast, n_agents)) < Z_BOUND
    for arm in (0, 1):
        assert abs(_welch_z(ref.q_final[:, arm], fast.q_final[:, arm])) < Z_BOUND
    # The per-pull fraction right, at a few pulls.
    for t in (100, 500, n_pulls - 1):
        k1, k2 = int(ref.prefers_right[t].sum()), int(fast.n_right[t])
        assert abs(_two_proportion_z(k1, n_agents, k2, n_agents)) < Z_BOUND
    # Mean loss over the last 200 pulls: per agent i.i.d., so its mean over agents has variance
    # var/n; the fast run gives the mean from its per-pull sums, the reference the variance.
    per_agent = ref.loss[-200:].mean(axis=0)
    fast_mean = (fast.loss_sum_right[-200:] + fast.loss_sum_left[-200:]).sum() / (200 * n_agents)
    se = np.sqrt(2 * per_agent.var(ddof=1) / n_agents)
    assert abs(per_agent.mean() - fast_mean) / se < Z_BOUND


def test_detects_a_wrong_learner():
    # The distribution test must be able to fail: a learner with a larger alpha is told apart.
    n_agents, n_pulls = 3000, 1500
    arms = BanditArms(0.0, 0.5, 1.0, 8.0)
    base = TabularConfig(alpha=0.1, gamma=0.9, epsilon=1.0, epsilon_decay=0.995)
    other = TabularConfig(alpha=0.15, gamma=0.9, epsilon=1.0, epsilon_decay=0.995)
    ref = run_tabular(base, arms, n_agents, n_pulls, seed=11, record=())
    fast = simulate(other, arms, n_agents, n_pulls, seed=12, record="final")
    z = _two_proportion_z(int(ref.final_prefers_right.sum()), n_agents, int(fast.final_prefers_right.sum()), n_agents)
    assert abs(z) > Z_BOUND


# -- determinism -------------------------------------------------------------------------------------


def test_same_numbers_for_any_thread_count():
    config = TabularConfig()
    asrn = ASRNConfig(calibration=100)
    threads = min(2, numba.config.NUMBA_NUM_THREADS)
    before = numba.get_num_threads()
    try:
        runs = []
        for n in (1, threads):
            numba.set_num_threads(n)
            runs.append(simulate(config, FIG2_ARMS, 300, 1000, seed=4, asrn=asrn, record="summary"))
    finally:
        numba.set_num_threads(before)
    a, b = runs
    np.testing.assert_array_equal(a.q_final, b.q_final)
    np.testing.assert_array_equal(a.n_right, b.n_right)
    np.testing.assert_array_equal(a.loss_sum_right, b.loss_sum_right)
    np.testing.assert_array_equal(a.loss_sum_left, b.loss_sum_left)


def test_record_modes_agree_and_seed_matters():
    config = TabularConfig()
    asrn = ASRNConfig(calibration=50)
    summary = simulate(config, FIG2_ARMS, 70, 500, seed=2, asrn=asrn, record="summary")
    trace = simulate(config, FIG2_ARMS, 70, 500, seed=2, asrn=asrn, record="trace")
    final = simulate(config, FIG2_ARMS, 70, 500, seed=2, asrn=asrn, record="final")
    np.testing.assert_array_equal(summary.q_final, trace.q_final)
    np.testing.assert_array_equal(summary.q_final, final.q_final)
    np.testing.assert_array_equal(summary.n_right, trace.prefers_right.sum(axis=1))
    right, left = trace.mean_loss()
    masked = np.where(trace.prefers_right, trace.loss, np.nan)
    some = trace.prefers_right.any(axis=1)
    np.testing.assert_allclose(right[some], np.nanmean(masked[some], axis=1), rtol=1e-12)
    assert np.all(np.isnan(right) == ~some)
    assert np.all(np.isnan(left) == (trace.prefers_right.all(axis=1)))
    other = simulate(config, FIG2_ARMS, 70, 500, seed=3, asrn=asrn, record="final")
    assert not np.array_equal(other.q_final, final.q_final)


def test_summary_memory_is_bounded_by_what_is_recorded():
    run = simulate(TabularConfig(), FIG2_ARMS, 5000, 300, asrn=ASRNConfig(calibration=30), record="summary")
    assert run.reward is None and run.loss is None and run.q is None and run.prefers_right is None
    assert run.n_right.shape == run.loss_sum_right.shape == (300,) and run.q_final.shape == (5000, 2)


def test_grid_in_chunks_equals_grid_in_one_piece():
    config = TabularConfig()
    cells = [BanditArms(0.0, sl, 1.0, sr) for sl in (0.0, 1.0) for sr in (2.0, 9.0, 15.0)]
    whole = simulate(config, cells, 20, 400, seed=9, record="final")
    parts = [
        simulate(config, cells[i : i + 2], 20, 400, seed=9, record="final", agent_offset=i * 20) for i in (0, 2, 4)
    ]
    np.testing.assert_array_equal(whole.q_final, np.vstack([p.q_final for p in parts]))


def test_bad_input_is_refused():
    config = TabularConfig()
    with pytest.raises(ValueError, match="n_agents"):
        simulate(config, FIG2_ARMS, 0, 10)
    with pytest.raises(ValueError, match="record"):
        simulate(config, FIG2_ARMS, 1, 10, record="all")
    with pytest.raises(ValueError, match="stride"):
        simulate(config, FIG2_ARMS, 1, 10, record="trace", stride=2)
    with pytest.raises(ValueError, match="arms"):
        simulate(config, [], 1, 10)


def test_window_stats_add_up_to_the_traces():
    config = TabularConfig()
    run = simulate(
        config,
        FIG2_ARMS,
        30,
        300,
        seed=1,
        asrn=ASRNConfig(calibration=30),
        record="trace",
        windows=[(0, 300), (100, 200)],
    )
    for w, (lo, hi) in enumerate([(0, 300), (100, 200)]):
        right = run.prefers_right[lo:hi]
        np.testing.assert_allclose(run.window_stats[:, w, 0], np.where(right, run.loss[lo:hi], 0).sum(axis=0))
        np.testing.assert_array_equal(run.window_stats[:, w, 1], right.sum(axis=0))
        np.testing.assert_allclose(run.window_stats[:, w, 2], np.where(~right, run.loss[lo:hi], 0).sum(axis=0))
        np.testing.assert_array_equal(run.window_stats[:, w, 3], (~right).sum(axis=0))
