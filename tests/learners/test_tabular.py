"""The tabular Q-learner: closed forms, agreement of the two forms, determinism, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from asrn.envs.bandit import BanditArms
from asrn.experiments.demo import run_demo
from asrn.learners.tabular import TabularConfig, TabularQAgent, optimal_q, run_tabular
from asrn.scheme import ASRNConfig

ARMS = BanditArms(0.0, 0.0, 1.0, 10.0)


def test_optimal_q_is_the_fixed_point_of_each_rule():
    arms = BanditArms(0.5, 1.0, 2.0, 1.0)
    self_q = optimal_q(TabularConfig(gamma=0.9, bootstrap="self"), arms)
    np.testing.assert_allclose(self_q, [5.0, 20.0])
    max_q = optimal_q(TabularConfig(gamma=0.9, bootstrap="max"), arms)
    np.testing.assert_allclose(max_q, arms.mu + 0.9 * max_q.max())


def test_one_update_by_hand():
    # Deterministic arms, no exploration: Q_r starts at 10 and gets r = 2 with the self bootstrap.
    cfg = TabularConfig(alpha=0.5, gamma=0.9, epsilon=0.0, init="optimal")
    arms = BanditArms(0.0, 0.0, 1.0, 0.0)
    agent = TabularQAgent(cfg, arms, seed=0)
    agent.q[:] = [0.0, 10.0]
    rec = agent.pull()  # r = 1: Q_r <- 0.5 * 10 + 0.5 * (1 + 9) = 10
    assert rec["arm"] == 1 and rec["loss"] == 0.0 and rec["prefers_right"]
    agent.q[:] = [0.0, 4.0]
    rec = agent.pull()  # Q_r <- 0.5 * 4 + 0.5 * (1 + 3.6) = 4.3
    np.testing.assert_allclose(agent.q, [0.0, 4.3])
    np.testing.assert_allclose(rec["loss"], 0.3)
    max_agent = TabularQAgent(TabularConfig(alpha=0.5, gamma=0.9, epsilon=0.0, bootstrap="max"), arms, seed=0)
    max_agent.q[:] = [6.0, 1.0]  # greedy goes left; bootstrap from max = 6: 0.5*6 + 0.5*(0 + 5.4) = 5.7
    max_agent.pull()
    np.testing.assert_allclose(max_agent.q, [5.7, 1.0])


@pytest.mark.parametrize("bootstrap", ["self", "max"])
@pytest.mark.parametrize("init", ["optimal", "zeros", "random"])
@pytest.mark.parametrize("with_asrn", [False, True])
def test_vectorised_run_equals_the_per_step_agent(bootstrap, init, with_asrn):
    cfg = TabularConfig(alpha=0.1, gamma=0.9, epsilon=1.0, epsilon_decay=0.99, bootstrap=bootstrap, init=init)
    arms = BanditArms(0.0, 0.5, 1.0, 7.0)
    asrn = ASRNConfig(calibration=40, n_bins=4, wait=5) if with_asrn else None
    run = run_tabular(cfg, arms, 1, 300, seed=21, asrn=asrn, record=("reward", "prefers_right", "loss", "q"))
    agent = TabularQAgent(cfg, arms, seed=21, asrn=asrn)
    recs = [agent.pull() for _ in range(300)]
    np.testing.assert_array_equal(run.reward[:, 0], [x["reward"] for x in recs])
    np.testing.assert_array_equal(run.prefers_right[:, 0], [x["prefers_right"] for x in recs])
    np.testing.assert_array_equal(run.loss[:, 0], [x["loss"] for x in recs])
    np.testing.assert_array_equal(run.q[:, 0], [x["q"] for x in recs])


def test_asrn_changes_only_rewards_after_calibration():
    cfg = TabularConfig()
    plain = run_tabular(cfg, ARMS, 20, 200, seed=4, record=("loss", "reward"))
    noised = run_tabular(cfg, ARMS, 20, 200, seed=4, asrn=ASRNConfig(calibration=100), record=("loss", "reward"))
    np.testing.assert_array_equal(plain.loss[:100], noised.loss[:100])
    np.testing.assert_array_equal(plain.reward[:101], noised.reward[:101])
    assert not np.array_equal(plain.loss[100:], noised.loss[100:])


def test_same_seed_same_run_and_records_are_optional():
    a = run_tabular(TabularConfig(), ARMS, 50, 100, seed=8, asrn=ASRNConfig(calibration=20))
    b = run_tabular(TabularConfig(), ARMS, 50, 100, seed=8, asrn=ASRNConfig(calibration=20))
    np.testing.assert_array_equal(a.loss, b.loss)
    np.testing.assert_array_equal(a.q_final, b.q_final)
    c = run_tabular(TabularConfig(), ARMS, 50, 100, seed=8, asrn=ASRNConfig(calibration=20), record=())
    assert c.loss is None and c.reward is None
    np.testing.assert_array_equal(c.q_final, a.q_final)


def test_broken_armed_trap_and_cure():
    """Fig 2's parameters, 1000 agents: the trap (~0.00 prefer right) and the cure (~0.8)."""
    res = run_demo(agents=1000, pulls=10000, seed=0)
    assert res.fraction_right_without <= 0.02
    assert 0.7 <= res.fraction_right_with <= 0.9


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"alpha": 0.0}, r"alpha must be a real number in \(0, 1\]"),
        ({"alpha": 1.5}, r"alpha must be a real number in \(0, 1\]"),
        ({"gamma": 1.0}, r"gamma must be a real number in \[0, 1\)"),
        ({"gamma": -0.1}, r"gamma must be a real number in \[0, 1\)"),
        ({"epsilon": 2.0}, r"epsilon must be a real number in \[0, 1\]"),
        ({"bootstrap": "mean"}, "bootstrap must be one of 'self', 'max'"),
        ({"init": "ones"}, "init must be one of"),
        ({"alpha": float("nan")}, "alpha must be a real number"),
    ],
)
def test_bad_learner_config(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TabularConfig(**kwargs)


def test_bad_run_arguments():
    with pytest.raises(ValueError, match="n_agents must be an integer >= 1"):
        run_tabular(TabularConfig(), ARMS, 0, 10)
    with pytest.raises(ValueError, match="n_pulls must be an integer >= 1"):
        run_tabular(TabularConfig(), ARMS, 5, 2.5)
    with pytest.raises(ValueError, match="seed must be an integer >= 0"):
        run_tabular(TabularConfig(), ARMS, 5, 10, seed=-1)
    with pytest.raises(ValueError, match="record must be one of"):
        run_tabular(TabularConfig(), ARMS, 5, 10, record=("everything",))
