"""Rebooted ASRN (the follow-up paper's remedies): the learner-side reboot actions, by hand and against each other.

- 12-pull traces of every condition at a tiny T, checked against schedules written out by hand: the
  reboot pull, epsilon (its decay, its floor, its reset), alpha (halved), the scheme's calibration
  restart (which rewards pass unchanged), and every Q update from the reward learned;
- reboots are the scheme's own: :func:`reboot_due` says yes exactly where the scheme starts over;
- ``rasrn-eps-alpha`` with the factor 1 and no epsilon reset is ``rasrn``;
- the per-step agent, the vectorised learner and the compiled simulator agree on every condition
  (exactly where no randomness enters, in distribution otherwise).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from asrn.envs.karmed import KArms
from asrn.experiments.studies.rebooted import (
    ARMS,
    COMPARISONS,
    CONDITIONS,
    FLOOR,
    LEARNER,
    compare,
    condition,
    condition_names,
    conditions,
    early_calibration,
    group_means,
    scan_calibrations,
    scan_name,
    simulate_condition,
)
from asrn.learners.fast import simulate
from asrn.learners.reboot import reboot_count, reboot_due, reboot_pulls
from asrn.learners.tabular import TabularConfig, TabularQAgent, run_tabular
from asrn.scheme import ASRN, ASRNBatch, ASRNConfig
from asrn.stats import holm_adjust

T, P, K, BINS = 12, 6, 4, 2
"""The tiny game of the traces: one reboot at pull 6; K = 4 recorded, the fit at the 5th reward."""
FAST_DECAY = replace(LEARNER, epsilon_decay=0.5)
"""Decay 0.5 so that 12 pulls reach the floor 0.01."""

# Hand-written schedules of the 12 pulls (epsilon after the decay before the choice).
HALVES = [0.5, 0.25, 0.125, 0.0625, 0.03125, 0.015625, 0.0078125, 0.00390625, 0.001953125, 0.0009765625]
HALVES += [0.00048828125, 0.000244140625]
FLOORED = [0.5, 0.25, 0.125, 0.0625, 0.03125, 0.015625] + [0.0078125] * 6
RESET = [0.5, 0.25, 0.125, 0.0625, 0.03125, 0.015625, 0.5, 0.25, 0.125, 0.0625, 0.03125, 0.015625]
EPSILON = {
    "pure": [0.0] * 12,
    "exploration": HALVES,
    "exploration-floor": FLOORED,
    "asrn": HALVES,
    "rasrn": FLOORED,
    "rasrn-eps": RESET,
    "rasrn-eps-alpha": RESET,
    "asrn-early": HALVES,
    "asrn-floor": FLOORED,
    "reboot-eps-nonoise": RESET,
    "reboot-eps-alpha-nonoise": RESET,
}
HALVED = [0.1] * 6 + [0.05] * 6
ALPHA = {name: [0.1] * 12 for name in CONDITIONS} | {"rasrn-eps-alpha": HALVED, "reboot-eps-alpha-nonoise": HALVED}
PERIODIC = ("rasrn", "rasrn-eps", "rasrn-eps-alpha", "reboot-eps-nonoise", "reboot-eps-alpha-nonoise")
REBOOTS = {name: [False] * 12 for name in CONDITIONS}
for _name in PERIODIC:
    REBOOTS[_name] = [False] * 6 + [True] + [False] * 5
# Rewards that reach the learner unchanged: "c" recorded for a calibration, "f" the fit's reward,
# "n" noised (changed unless its bin's noise is 0; the *-nonoise schemes' bins all have 0).
# Periodic: 0-3 c, 4 f, 5 n; reboot: 6-9 c, 10 f, 11 n.
PHASES = {name: "cccccccccccc" for name in ("pure", "exploration", "exploration-floor")}
for _name in ("asrn", "asrn-early", "asrn-floor"):
    PHASES[_name] = "ccccfnnnnnnn"
for _name in PERIODIC:
    PHASES[_name] = "ccccfnccccfn"


def _tiny(name: str) -> tuple[TabularConfig, ASRNConfig | None]:
    cond = condition(name, T, period=P, calibration=K, n_bins=BINS, learner=FAST_DECAY)
    return cond.learner, cond.asrn


@pytest.mark.parametrize("name", CONDITIONS)
def test_a_12_pull_trace_of_each_condition_by_hand(name):
    learner, scheme = _tiny(name)
    agent = TabularQAgent(learner, ARMS, seed=5, asrn=scheme)
    assert agent.q.tolist() == [0.0, 1.0 / (1.0 - 0.9)]  # the true values mu / (1 - gamma), 10 up to rounding
    records, fits = [], []
    for _ in range(T):
        q_before = agent.q.copy()
        fits.append(None if scheme is None or not agent.asrn.calibrated else agent.asrn.fitted)
        rec = agent.pull()
        records.append(rec)
        # The update of the pulled arm from the reward learned, with this pull's alpha.
        a = rec["arm"]
        rec["v"] = abs(rec["alpha"] * (rec["reward"] + (0.9 * q_before[a] - q_before[a])))  # raw reward
        expected = q_before[a] + rec["alpha"] * (rec["learned"] + (0.9 * q_before[a] - q_before[a]))
        assert rec["q"][a] == expected and rec["q"][1 - a] == q_before[1 - a]
        assert rec["greedy"] == int(q_before[1] > q_before[0])  # the greedy choice from before the pull
    assert [r["epsilon"] for r in records] == EPSILON[name]
    assert [r["alpha"] for r in records] == ALPHA[name]
    assert [r["reboot"] for r in records] == REBOOTS[name]
    for i, (phase, r) in enumerate(zip(PHASES[name], records, strict=True)):
        if phase in "cf":
            assert r["learned"] == r["reward"], f"pull {i} ({phase}) must pass its reward unchanged"
            assert fits[i] is None or phase == "f" and i > 4, f"pull {i} ({phase}): no fit in force"
        else:
            # Noised by the fit in force: changed exactly when the bin of v (raw reward) has noise.
            noise = fits[i].N[fits[i].bin_index(r["v"])]
            assert (r["learned"] != r["reward"]) == (noise > 0), f"pull {i}"
            if name.endswith("-nonoise"):
                assert noise == 0.0 and r["learned"] == r["reward"]
    if name == "pure":
        assert all(r["arm"] == 1 for r in records)  # greedy on the right arm, never exploring


def test_the_calibration_restarts_at_the_reboot_on_the_pulls_own_pairs():
    learner, scheme = _tiny("rasrn-eps-alpha")
    agent = TabularQAgent(learner, ARMS, seed=5, asrn=scheme)
    calibrated, recorded = [], []
    for _ in range(T):
        agent.pull()
        calibrated.append(agent.asrn.calibrated)
        recorded.append(len(agent.asrn._v))
    # After pulls 0-3 the buffer fills, pull 4 fits, pull 5 is noised and ends the period (the scheme
    # starts over); pulls 6-9 fill a fresh buffer, 10 refits, 11 is noised and ends the next period.
    assert calibrated == [False] * 4 + [True, False] + [False] * 4 + [True, False]
    assert recorded == [1, 2, 3, 4, 0, 0, 1, 2, 3, 4, 0, 0]
    assert reboot_count(agent.asrn) == 2 and reboot_due(agent.asrn)  # the next reward (pull 12) reboots again


@pytest.mark.parametrize("batch", [False, True])
def test_reboot_due_is_the_schemes_own_restart(batch):
    cfg = ASRNConfig(calibration=3, n_bins=2, refit="periodic", period=7, wait=2)
    rng = np.random.default_rng(0)
    scheme = ASRNBatch(1, cfg, rng) if batch else ASRN(cfg, rng)
    due = []
    for _ in range(40):
        due.append(reboot_due(scheme))
        v, r = rng.exponential(size=1), rng.normal(size=1)
        scheme(v, r) if batch else scheme(float(v[0]), float(r[0]))
    assert [i for i, d in enumerate(due) if d] == [9, 16, 23, 30, 37] == list(reboot_pulls(cfg, 40))
    assert not reboot_due(ASRN(ASRNConfig(calibration=3, n_bins=2), rng))


def test_rasrn_eps_alpha_with_factor_1_and_no_reset_is_rasrn():
    rasrn = condition("rasrn", 3000)
    same = condition("rasrn-eps-alpha", 3000)
    same = replace(same, learner=replace(same.learner, reboot_alpha=1.0, reboot_epsilon=False, epsilon_min=FLOOR))
    assert same.learner == rasrn.learner and same.asrn == rasrn.asrn
    a = run_tabular(rasrn.learner, ARMS, 20, 3000, seed=1, asrn=rasrn.asrn, record=("q",))
    b = run_tabular(same.learner, ARMS, 20, 3000, seed=1, asrn=same.asrn, record=("q",))
    np.testing.assert_array_equal(a.q, b.q)
    fa = simulate(rasrn.learner, ARMS, 50, 3000, seed=1, asrn=rasrn.asrn)
    fb = simulate(same.learner, ARMS, 50, 3000, seed=1, asrn=same.asrn)
    np.testing.assert_array_equal(fa.q_final, fb.q_final)
    np.testing.assert_array_equal(fa.agent_right, fb.agent_right)
    # ...and the reboot actions do act: the real rasrn-eps-alpha learns differently.
    full = condition("rasrn-eps-alpha", 3000)
    c = run_tabular(full.learner, ARMS, 20, 3000, seed=1, asrn=full.asrn, record=("q",))
    assert not np.array_equal(a.q, c.q)


@pytest.mark.parametrize("name", CONDITIONS)
def test_the_vectorised_learner_equals_the_per_step_agent(name):
    learner, scheme = _tiny(name)
    learner = replace(learner, epsilon_decay=0.9)
    run = run_tabular(learner, ARMS, 1, 60, seed=3, asrn=scheme, record=("q", "reward", "greedy"))
    agent = TabularQAgent(learner, ARMS, seed=3, asrn=scheme)
    recs = [agent.pull() for _ in range(60)]
    np.testing.assert_array_equal(run.q[:, 0], np.array([r["q"] for r in recs]))
    np.testing.assert_array_equal(run.reward[:, 0], [r["reward"] for r in recs])


@pytest.mark.parametrize(
    "name",
    ["rasrn", "rasrn-eps", "rasrn-eps-alpha", "asrn", "exploration-floor", "asrn-floor", "reboot-eps-alpha-nonoise"],
)
def test_compiled_equals_the_python_learner_exactly_without_randomness(name):
    # Noiseless arms and no exploration: no draw at all, so both give the same numbers bit for bit,
    # through the calibrations, the reboots and the halved alphas. Zeros start, left pays more.
    arms = KArms(mu=(1.0, 0.5), sigma=(0.0, 0.0))
    cond = condition(name, 40, period=10, calibration=4, n_bins=2, learner=replace(LEARNER, epsilon=0.0, init="zeros"))
    fast = simulate(cond.learner, arms, 3, 40, seed=0, asrn=cond.asrn, record="trace")
    agent = TabularQAgent(cond.learner, arms, seed=0, asrn=cond.asrn)
    q = np.array([agent.pull()["q"] for _ in range(40)])
    for a in range(3):
        np.testing.assert_array_equal(fast.q[:, a], q)
    if name in ("rasrn-eps-alpha", "reboot-eps-alpha-nonoise"):
        assert agent.alpha == 0.1 * 0.5**3  # reboots at 10, 20, 30
    assert fast.good_share.tolist() == [0.0] * 3  # the left arm is the better one here: never right
    np.testing.assert_array_equal(fast.agent_gain, np.full(3, 40.0))


def _welch_z(a, b):
    se = np.sqrt(a.var(ddof=1) / a.size + b.var(ddof=1) / b.size)
    return 0.0 if se == 0 else (a.mean() - b.mean()) / se


@pytest.mark.parametrize("name", CONDITIONS)
def test_compiled_matches_the_python_learner_in_distribution(name):
    # Different generators: the per-agent good share and gain must agree in distribution (|z| < 4).
    pulls = 2000
    cond = condition(name, pulls)  # P = 400, K = 40 (asrn: K = 200), 5 bins
    ref = run_tabular(cond.learner, ARMS, 400, pulls, seed=11, asrn=cond.asrn, record=("prefers_right", "reward"))
    fast = simulate(cond.learner, ARMS, 2000, pulls, seed=11, asrn=cond.asrn)
    ref_good, ref_gain = ref.prefers_right.mean(axis=0), ref.reward.sum(axis=0)
    assert abs(_welch_z(fast.good_share, ref_good)) < 4.0
    assert abs(_welch_z(fast.agent_gain, ref_gain)) < 4.0


def test_conditions_are_spec_9s_settings():
    by_name = {c.name: c for c in conditions(10**6)}
    assert (
        list(by_name)
        == condition_names(10**6)
        == [*CONDITIONS, "asrn-k100", "asrn-k300"]
        + [
            "asrn-k3000",
            "asrn-k10000",
            "asrn-k30000",
        ]
    )
    assert ARMS.mu == (0.0, 1.0) and ARMS.sigma == (0.5, 7.0)
    assert by_name["pure"].learner.epsilon == 0.0 and by_name["pure"].asrn is None
    assert by_name["asrn"].asrn == ASRNConfig(calibration=10**5, n_bins=5)
    periodic = ASRNConfig(calibration=20000, n_bins=5, refit="periodic", period=200000)
    for name in ("rasrn", "rasrn-eps", "rasrn-eps-alpha"):
        assert by_name[name].asrn == periodic
    # The controls: one change each from a follow-up condition.
    assert by_name["asrn-early"].asrn == ASRNConfig(calibration=1000, n_bins=5)
    assert by_name["asrn-early"].learner == by_name["asrn"].learner == LEARNER
    assert by_name["asrn-floor"].asrn == by_name["asrn"].asrn
    assert by_name["asrn-floor"].learner == by_name["rasrn"].learner == replace(LEARNER, epsilon_min=FLOOR)
    silent = replace(periodic, uniform_sigma=0.0)
    assert by_name["reboot-eps-nonoise"].asrn == by_name["reboot-eps-alpha-nonoise"].asrn == silent
    assert by_name["reboot-eps-nonoise"].learner == by_name["rasrn-eps"].learner
    assert by_name["reboot-eps-alpha-nonoise"].learner == by_name["rasrn-eps-alpha"].learner
    for k in (100, 300, 3000, 10000, 30000):
        assert by_name[f"asrn-k{k}"].asrn == ASRNConfig(calibration=k, n_bins=5)
        assert by_name[f"asrn-k{k}"].learner == LEARNER
    floors = [0.0, 0.0, 0.01, 0.0, 0.01, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0]
    assert [by_name[n].learner.epsilon_min for n in CONDITIONS] == floors
    assert [by_name[n].learner.reboot_epsilon for n in CONDITIONS] == [False] * 5 + [True] * 2 + [False] * 2 + [
        True
    ] * 2
    assert [by_name[n].learner.reboot_alpha for n in CONDITIONS] == [1.0] * 6 + [0.5] + [1.0] * 3 + [0.5]
    assert list(reboot_pulls(periodic, 10**6)) == [200000, 400000, 600000, 800000]
    np.testing.assert_array_equal(group_means(np.arange(25.0)), [4.5, 14.5])


def test_the_calibration_scan_and_the_early_k():
    assert scan_calibrations(10**6) == [100, 300, 1000, 3000, 10000, 30000, 100000]
    assert scan_calibrations(10**5) == [100, 300, 1000, 3000, 10000]
    assert scan_calibrations(5000) == [100, 300, 500] and scan_calibrations(500) == [50]
    assert [scan_name(k, 10**5) for k in scan_calibrations(10**5)] == [
        "asrn-k100",
        "asrn-k300",
        "asrn-early",
        "asrn-k3000",
        "asrn",
    ]
    assert early_calibration(10**6) == early_calibration(10**4) == 1000 and early_calibration(500) == 50
    assert condition_names(500) == list(CONDITIONS)  # the scan's only point is asrn itself
    assert condition("asrn-k250", 10**4).asrn.calibration == 250


def test_the_reboots_without_noise_change_no_reward():
    # The learner's reboot actions off, a scheme with sigma 0 is no scheme: the same agents, pull for
    # pull (the noise draws come from streams of their own).
    pulls = 5000
    quiet = condition("reboot-eps-nonoise", pulls)
    quiet = replace(quiet, learner=replace(quiet.learner, reboot_epsilon=False))
    a = simulate_condition(quiet, 200, pulls, seed=4)
    b = simulate_condition(condition("exploration", pulls), 200, pulls, seed=4)
    np.testing.assert_array_equal(a.good_share, b.good_share)
    np.testing.assert_array_equal(a.agent_gain, b.agent_gain)
    # ...and the reboots act: epsilon back to 1 at pulls 1000, 2000, ... changes the agents.
    c = simulate_condition(condition("reboot-eps-nonoise", pulls), 200, pulls, seed=4)
    assert c.good_share.mean() > b.good_share.mean() + 0.05


def test_the_paired_family_is_holm_adjusted_and_reads_its_direction():
    rng = np.random.default_rng(0)
    base = rng.uniform(size=300)
    goods = {name: base.copy() for name in CONDITIONS}
    goods["rasrn"] = base + 0.01  # every agent better
    goods["asrn-early"] = base - rng.uniform(0, 0.02, 300)  # every agent worse than asrn
    out = compare(goods, seed=1)
    assert [(c["x"], c["y"]) for c in out] == [(x, y) for x, y, _ in COMPARISONS]
    by_pair = {(c["x"], c["y"]): c for c in out}
    assert by_pair[("rasrn", "asrn")]["verdict"] == "higher" and by_pair[("rasrn", "asrn")]["better"] == 300
    assert by_pair[("asrn-early", "asrn")]["verdict"] == "lower"
    assert by_pair[("rasrn", "asrn")]["mean_difference"]["value"] == pytest.approx(0.01)
    assert by_pair[("rasrn", "asrn")]["p_value"] == 1 / 10001  # no sign flip comes near: the floor
    same = by_pair[("rasrn-eps", "asrn")]
    assert same["p_value"] == same["p_holm"] == 1.0 and same["verdict"] == "no difference resolved"
    assert same["p_x_beats_y"]["value"] == 0.5 and same["ties"] == 300
    for c in out:
        assert c["p_value"] <= c["p_holm"] <= 1.0
    # Holm over the family, against its definition.
    assert [c["p_holm"] for c in out] == pytest.approx(holm_adjust(np.array([c["p_value"] for c in out])))
    smallest = min(out, key=lambda c: c["p_value"])
    assert smallest["p_holm"] == pytest.approx(min(1.0, len(out) * smallest["p_value"]))
    # The verdict follows the mean, not the count of agents: most agents better, the mean lower.
    mixed = base.copy()
    mixed[:200] += 0.01
    mixed[200:] -= 0.05
    row = {c["x"]: c for c in compare({**goods, "reboot-eps-nonoise": mixed}, seed=1)}["reboot-eps-nonoise"]
    assert row["better"] == 200 and row["worse"] == 100 and row["verdict"] == "lower"


def test_bad_reboot_settings_are_refused():
    with pytest.raises(ValueError, match="reboot_alpha"):
        TabularConfig(reboot_alpha=0.0)
    with pytest.raises(ValueError, match="epsilon_min"):
        TabularConfig(epsilon_min=-0.1)
    with pytest.raises(ValueError, match="reboot_epsilon"):
        TabularConfig(reboot_epsilon="yes")
    with pytest.raises(ValueError, match="unknown condition"):
        condition("rasrn-all", 1000)
