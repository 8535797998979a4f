"""The k-armed bandit, changing arms and the refit strategies, in every form: env, vector bandit,
tabular learner, compiled simulator.

- two arms give the numbers the two-armed code gave (values recorded from it before the k-armed
  generalisation, same seeds);
- a pull sequence worked out by hand for three deterministic arms, with a switch at a stated pull;
- the phases of ASRN counted by hand, per agent, in the simulator's traces: exactly
  ``wait + K + 1`` rewards pass unchanged (the fit's reward included), and the periodic refit
  starts over at the stated counts, as the scheme does;
- determinism across thread counts, and agreement in distribution with the numpy learner.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest
from scipy import stats

from asrn.envs.bandit import BanditArms, TwoArmedBanditEnv
from asrn.envs.karmed import KArmedBanditEnv, KArms, Switch, VectorKArmedBandit
from asrn.learners.fast import simulate
from asrn.learners.tabular import TabularConfig, TabularQAgent, run_tabular
from asrn.scheme import ASRN, ASRNConfig

Z_BOUND = 4.0

# -- two arms: today's numbers ---------------------------------------------------------------------


def test_two_arms_give_the_recorded_two_armed_numbers():
    # Recorded from the two-armed simulator and learner (ASRN off), same seeds and settings.
    cfg = TabularConfig(alpha=0.1, gamma=0.9, epsilon=1.0, epsilon_decay=0.99)
    arms = BanditArms(0.0, 0.5, 1.0, 7.0)
    for form in (arms, KArms((0.0, 1.0), (0.5, 7.0))):
        fast = simulate(cfg, form, 130, 400, seed=3, record="summary")
        assert fast.q_final[[0, 7, 129]].tolist() == [
            [-0.20055976472484038, 9.746394961369278],
            [-0.3756445656329845, 18.281555580096104],
            [0.0035232172344891247, 7.927781523921183],
        ]
        assert int(fast.n_right.sum()) == 49117
        assert float(fast.loss_sum_right.sum()) == 24163.169947497336
        assert float(fast.loss_sum_left.sum()) == 187.96284825336363
        tab = run_tabular(cfg, form, 20, 300, seed=5, record=("prefers_right",))
        assert tab.q_final[[0, 19]].tolist() == [
            [-0.5008576991619396, 6.038877315743241],
            [0.3935206116821919, -1.9921148136019153],
        ]
        assert int(tab.prefers_right.sum()) == 5594
    rand = simulate(TabularConfig(init="random"), arms, 10, 50, seed=8, record="final")
    assert rand.q_final[[0, 9]].tolist() == [
        [0.854893624224107, -0.5367133144565073],
        [-0.1804531156305863, 4.0811352254740925],
    ]


def test_two_armed_env_and_k_armed_env_draw_the_same():
    two, k = TwoArmedBanditEnv(0.0, 0.5, 1.0, 7.0), KArmedBanditEnv(mu=[0.0, 1.0], sigma=[0.5, 7.0])
    two.reset(seed=4)
    k.reset(seed=4)
    for action in [0, 1, 1, 0, 1, 1]:
        assert two.step(action)[1] == k.step(action)[1]


# -- three arms by hand, with a switch ---------------------------------------------------------------

HAND = KArms(mu=(-1.0, 2.0, 1.0), sigma=(0.0, 0.0, 0.0), switches=(Switch(3, (-1.0, -2.0, 1.0), (0.0, 0.0, 0.0)),))
HAND_CFG = TabularConfig(alpha=0.5, gamma=0.0, epsilon=0.0, init="zeros")
# Q starts at 0 0 0; greedy ties go to the lowest index. Pull 0: arm 0 pays -1, Q0 = -0.5.
# Pulls 1, 2: arm 1 (a tie of arms 1 and 2) pays 2: Q1 = 1, 1.5. From pull 3 on arm 1 pays -2:
# Q1 = 0.75 - 1 = -0.25, so pulls 4, 5 go to arm 2, paying 1: Q2 = 0.5, 0.75.
HAND_GREEDY = [0, 1, 1, 1, 2, 2]
HAND_REWARD = [-1.0, 2.0, 2.0, -2.0, 1.0, 1.0]
HAND_Q = [[-0.5, 0, 0], [-0.5, 1, 0], [-0.5, 1.5, 0], [-0.5, -0.25, 0], [-0.5, -0.25, 0.5], [-0.5, -0.25, 0.75]]


def test_three_arms_by_hand_in_every_form():
    fast = simulate(HAND_CFG, HAND, 3, 6, seed=1, record="trace")
    for a in range(3):
        assert fast.greedy[:, a].tolist() == HAND_GREEDY
        assert fast.reward[:, a].tolist() == HAND_REWARD
        np.testing.assert_array_equal(fast.q[:, a], HAND_Q)
    tab = run_tabular(HAND_CFG, HAND, 2, 6, seed=1, record=("greedy", "reward", "q", "best_arm"))
    assert tab.greedy[:, 0].tolist() == HAND_GREEDY and tab.reward[:, 1].tolist() == HAND_REWARD
    np.testing.assert_array_equal(tab.q[:, 0], HAND_Q)
    assert tab.best_arm[:, 0].tolist() == [1, 1, 1, 2, 2, 2]  # the switch at pull 3 makes arm 2 best
    agent = TabularQAgent(HAND_CFG, HAND, seed=1)
    records = [agent.pull() for _ in range(6)]
    assert [r["greedy"] for r in records] == HAND_GREEDY and [r["reward"] for r in records] == HAND_REWARD
    env = KArmedBanditEnv(mu=HAND.mu, sigma=HAND.sigma, switches=[{"pull": 3, "mu": (-1, -2, 1), "sigma": (0, 0, 0)}])
    env.reset(seed=0)
    assert [env.step(a)[1] for a in (1, 1, 1, 1, 1)] == [2.0, 2.0, 2.0, -2.0, -2.0]


def test_the_switch_happens_at_the_stated_pull_and_the_best_arm_follows():
    arms = KArms((0.0, 1.0, 0.5), (0.0, 0.0, 0.0), switches=(Switch(40, (2.0, 1.0, 0.5), (0.0, 0.0, 0.0)),))
    cfg = TabularConfig(epsilon=0.0, init="zeros")
    run = simulate(cfg, arms, 4, 60, record="trace", track_best=True)
    # Greedy on zeros goes to arm 0, which pays 0 until pull 40 and 2 from pull 40 on.
    assert np.all(run.reward[:40] == 0.0) and np.all(run.reward[40:] == 2.0)
    # From pull 40 on the greedy arm 0 (still Q 0 before that pull's update) is the best arm.
    np.testing.assert_array_equal(run.n_best, np.r_[np.zeros(40), np.full(20, 4)])
    np.testing.assert_allclose(run.regret_sum, np.r_[np.full(40, 4.0), np.zeros(20)])
    assert np.all(run.best_final == 0) and np.all(run.final_on_best)


def test_exploration_is_uniform_over_the_k_arms():
    cfg = TabularConfig(epsilon=1.0, epsilon_decay=1.0, init="zeros")
    k = 5
    arms = KArms(tuple(float(10 * a) for a in range(k)), (0.0,) * k)
    run = simulate(cfg, arms, 20000, 1, record="trace")
    counts = np.bincount((run.reward[0] / 10).astype(int), minlength=k)
    assert stats.chisquare(counts).pvalue > 1e-4
    skewed = np.array([counts[0] + 600, *counts[1:-1], counts[-1] - 600])
    assert stats.chisquare(skewed).pvalue < 1e-4  # the test can fail


def test_drift_moves_every_mean_by_the_stated_step():
    arms = KArms((0.0, 1.0, 2.0), (0.0, 0.0, 0.0), drift=0.01)
    bandit = VectorKArmedBandit(20000, arms, np.random.default_rng(0))
    for _ in range(25):
        bandit.pull(np.zeros(20000, dtype=np.int64))
    steps = bandit.means - np.array(arms.mu)
    assert abs(steps.std() - 0.01 * 5) < 0.002 and abs(steps.mean()) < 0.001
    # The env draws the reward first, then the k steps, from its own generator: the vector form's order.
    env = KArmedBanditEnv(mu=arms.mu, sigma=(1.0, 1.0, 1.0), drift=0.01)
    env.reset(seed=3)
    vec = VectorKArmedBandit(1, KArms(arms.mu, (1.0, 1.0, 1.0), drift=0.01), np.random.default_rng(3))
    assert [env.step(a)[1] for a in (0, 2, 1)] == [float(vec.pull(np.array([a]))[0]) for a in (0, 2, 1)]


# -- ASRN's phases counted by hand -----------------------------------------------------------------------


def _unchanged(run, cfg: TabularConfig, q0: np.ndarray) -> np.ndarray:
    """Per pull and agent: did the update use the raw reward? Recomputed from the trace: with
    epsilon 0 the arm is the greedy one, and the loss equals ``|alpha (r + gamma Q(a) - Q(a))|``
    bit for bit exactly when the reward was not noised (every noised reward gets noise > 0 here)."""
    q_before = np.concatenate([np.broadcast_to(q0, (1, *run.q.shape[1:])), run.q[:-1]])
    rows = np.arange(run.q.shape[1])
    q_a = q_before[np.arange(run.q.shape[0])[:, None], rows[None, :], run.greedy]
    v = np.abs(cfg.alpha * (run.reward + (cfg.gamma * q_a - q_a)))
    return run.loss == v


NOISY_CFG = TabularConfig(alpha=0.1, gamma=0.9, epsilon=0.0)
NOISY_ARMS = KArms((0.0, 1.0, 0.5), (1.0, 3.0, 2.0))


def _pattern(asrn: ASRNConfig, pulls: int) -> np.ndarray:
    run = simulate(NOISY_CFG, NOISY_ARMS, 6, pulls, seed=2, asrn=asrn, record="trace")
    from asrn.learners.tabular import optimal_q

    same = _unchanged(run, NOISY_CFG, optimal_q(NOISY_CFG, NOISY_ARMS))
    assert np.all(same == same[:, :1]), "every agent has the same phases"
    return same[:, 0]


def _scheme_pattern(asrn: ASRNConfig, pulls: int) -> np.ndarray:
    scheme = ASRN(asrn, np.random.default_rng(0))
    r = np.arange(1.0, pulls + 1)
    return np.array([scheme(0.1, x) == x for x in r])


@pytest.mark.parametrize("wait", [0, 7])
def test_exactly_wait_plus_k_plus_one_rewards_pass_unchanged(wait):
    # uniform_sigma puts noise > 0 in every bin, so each noised reward changes.
    asrn = ASRNConfig(calibration=40, n_bins=4, wait=wait, uniform_sigma=0.5)
    same = _pattern(asrn, 120)
    assert same[: wait + 41].all() and not same[wait + 41 :].any()
    assert int(same.sum()) == wait + 40 + 1
    np.testing.assert_array_equal(same, _scheme_pattern(asrn, 120))


def test_periodic_refit_starts_over_at_the_stated_counts():
    asrn = ASRNConfig(calibration=20, n_bins=4, wait=5, refit="periodic", period=50, uniform_sigma=0.5)
    same = _pattern(asrn, 190)
    # Calibrations start at 5, 55, 105, 155: 20 recorded + 1 at the fit pass unchanged each time.
    expected = np.zeros(190, dtype=bool)
    expected[:5] = True
    for start in (5, 55, 105, 155):
        expected[start : start + 21] = True
    np.testing.assert_array_equal(same, expected)
    np.testing.assert_array_equal(same, _scheme_pattern(asrn, 190))


def test_window_refit_noises_throughout_after_the_first_fit():
    asrn = ASRNConfig(calibration=20, n_bins=4, refit="window", window=15, refit_interval=10, uniform_sigma=0.5)
    same = _pattern(asrn, 100)
    assert same[:21].all() and not same[21:].any()
    np.testing.assert_array_equal(same, _scheme_pattern(asrn, 100))


def test_without_noise_the_kernel_follows_the_scheme_exactly_for_every_refit():
    # Noiseless arms and no exploration: nothing random, so the simulator must equal the numpy
    # learner (whose ASRN is the scheme's batch form) pull for pull, whatever the refit does.
    cfg = TabularConfig(alpha=0.3, gamma=0.8, epsilon=0.0, init="zeros")
    arms = KArms((0.5, -0.2, 0.1), (0.0, 0.0, 0.0), switches=(Switch(30, (0.0, 0.4, -0.3), (0.0, 0.0, 0.0)),))
    for asrn in (
        ASRNConfig(calibration=10, n_bins=5, wait=3, refit="periodic", period=25),
        ASRNConfig(calibration=10, n_bins=5, refit="window", window=8, refit_interval=6),
    ):
        fast = simulate(cfg, arms, 2, 80, seed=5, asrn=asrn, record="trace")
        ref = run_tabular(cfg, arms, 1, 80, seed=0, asrn=asrn, record=("q", "greedy"))
        np.testing.assert_allclose(fast.q[:, 1], ref.q[:, 0], rtol=1e-14, atol=1e-14)
        np.testing.assert_array_equal(fast.greedy[:, 0], ref.greedy[:, 0])


# -- determinism and agreement in distribution --------------------------------------------------------


def test_same_numbers_for_any_thread_count_with_changes_and_refits():
    arms = KArms(
        (0.0, 0.0, 1.0), (0.0, 0.5, 10.0), switches=(Switch(300, (0.0, 1.0, 0.5), (10.0, 0.0, 0.5)),), drift=0.01
    )
    asrn = ASRNConfig(calibration=100, refit="periodic", period=250)
    before = numba.get_num_threads()
    runs = []
    try:
        for n in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(n)
            runs.append(simulate(TabularConfig(), arms, 300, 800, seed=4, asrn=asrn, stride=10, track_best=True))
    finally:
        numba.set_num_threads(before)
    a, b = runs
    for name in ("q_final", "n_right", "loss_sum_right", "n_best", "regret_sum", "best_final"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


@pytest.mark.parametrize(
    "asrn",
    [None, ASRNConfig(calibration=120, refit="periodic", period=400), ASRNConfig(calibration=120, refit="window")],
    ids=["plain", "periodic", "window"],
)
def test_matches_run_tabular_in_distribution_on_a_changing_k_armed_bandit(asrn):
    n_agents, n_pulls = 2000, 900
    cfg = TabularConfig(epsilon_decay=0.995)
    arms = KArms((0.0, 0.0, 1.0), (0.0, 0.5, 8.0), switches=(Switch(450, (0.0, 1.0, 0.0), (0.5, 8.0, 0.0)),))
    ref = run_tabular(cfg, arms, n_agents, n_pulls, seed=11, asrn=asrn, record=())
    fast = simulate(cfg, arms, n_agents, n_pulls, seed=12, asrn=asrn, record="final")
    for arm in range(3):
        k1, k2 = int((ref.q_final.argmax(axis=1) == arm).sum()), int((fast.final_greedy == arm).sum())
        p = (k1 + k2) / (2 * n_agents)
        se = np.sqrt(max(p * (1 - p), 1e-12) * 2 / n_agents)
        assert abs(k1 - k2) / n_agents / se < Z_BOUND
        a, b = ref.q_final[:, arm], fast.q_final[:, arm]
        assert abs(a.mean() - b.mean()) / np.sqrt(a.var() / n_agents + b.var() / n_agents + 1e-300) < Z_BOUND


def test_bad_arms_are_refused():
    with pytest.raises(ValueError, match="at least 2 arms"):
        KArms((1.0,), (0.0,))
    with pytest.raises(ValueError, match="one length"):
        KArms((0.0, 1.0), (0.0, 1.0, 2.0))
    with pytest.raises(ValueError, match="strictly increasing"):
        KArms((0.0, 1.0), (0.0, 1.0), switches=(Switch(5, (0, 1), (0, 1)), Switch(5, (1, 0), (0, 1))))
    with pytest.raises(ValueError, match="every cell"):
        simulate(TabularConfig(), [KArms((0.0, 1.0), (0.0, 1.0)), KArms((0.0, 1.0, 2.0), (0.0, 1.0, 1.0))], 2, 5)
    with pytest.raises(ValueError, match="period"):
        ASRNConfig(calibration=10, refit="periodic", period=11)
    env = KArmedBanditEnv(mu=[0, 1, 2], sigma=[0, 0, 0])
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be an arm in 0..2"):
        env.step(3)
