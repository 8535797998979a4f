"""asrn.wrappers.ASRNReward: ASRN between a Gymnasium environment and any learner, from the learner's v."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest

import asrn
from asrn import ASRN, ASRNConfig
from asrn.envs.wrappers import ASRNReward, Transition, UniformRewardNoise

gym.register_envs(asrn)
ALPHA, GAMMA = 0.1, 0.9
CONFIG = ASRNConfig(calibration=50, n_bins=2)


def _bandit():
    return gym.make("asrn/BrokenArmedBandit-v0")


def _q_learning(env, pulls: int, seed: int = 1):
    """A tabular Q-learner on the bandit, learning from what the wrapper returns; its record."""
    q = np.array([0.0, 10.0])
    rng = np.random.default_rng(seed)
    rows = []
    for t in range(pulls):
        a = int(rng.integers(2)) if rng.random() < 0.999 ** (t + 1) else int(q[1] > q[0])
        _, r, _, _, info = env.step(a)
        q[a] += ALPHA * (r + GAMMA * q[a] - q[a])
        rows.append((a, r, info["raw_reward"], info["update_size"]))
    return q, rows


def _wrapped(q_ref: dict, seed: int | None = 0, config: ASRNConfig = CONFIG) -> ASRNReward:
    def update_size(t: Transition) -> float:
        q = q_ref["q"]
        return abs(ALPHA * (t.reward + GAMMA * q[t.action] - q[t.action]))

    return ASRNReward(_bandit(), update_size=update_size, config=config, seed=seed)


def test_the_wrapper_is_the_scheme_fed_the_learners_v():
    # The wrapper's rewards are the scheme's, fed the same (v, r) in the same order from the same generator.
    q = np.array([0.0, 10.0])
    env = ASRNReward(_bandit(), lambda t: abs(ALPHA * (t.reward + GAMMA * q[t.action] - q[t.action])), CONFIG, seed=4)
    env.reset(seed=0)
    direct = ASRN(CONFIG, rng=copy.deepcopy(env.noise_rng))
    plain = _bandit()
    plain.reset(seed=0)
    rng = np.random.default_rng(2)
    for _ in range(300):
        a = int(rng.integers(2))
        _, r, _, _, info = env.step(a)
        raw = plain.step(a)[1]
        assert info["raw_reward"] == raw  # the environment's own numbers are untouched
        v = abs(ALPHA * (raw + GAMMA * q[a] - q[a]))
        assert info["update_size"] == v and r == direct(v, raw)
        q[a] += ALPHA * (r + GAMMA * q[a] - q[a])
    assert env.scheme.calibrated and env.scheme.noised == 300 - CONFIG.calibration - 1


def test_rewards_pass_unchanged_until_the_fit_then_the_boring_arm_is_noised():
    ref = {"q": np.array([0.0, 10.0])}
    env = _wrapped(ref)
    env.reset(seed=0)
    q, rows = _q_learning(env, 2000)
    a, used, raw, _ = (np.array(col) for col in zip(*rows, strict=True))
    k = CONFIG.calibration + 1
    np.testing.assert_array_equal(used[:k], raw[:k])  # wait, calibration and the fit's own reward
    assert np.all(raw[a == 0] == 0.0)  # the boring arm pays exactly 0 ...
    assert np.std(used[k:][a[k:] == 0]) > 1.0  # ... and is learned from with noise of the other arm's spread
    assert env.scheme.N.max() > 1.0 and env.scheme.N.min() == 0.0


def test_the_transition_holds_the_step():
    seen = []
    env = ASRNReward(gym.make("asrn/DeepBandit-v0", n_features=3), lambda t: seen.append(t) or 0.5, CONFIG, seed=0)
    obs, _ = env.reset(seed=3)
    next_obs, r, terminated, truncated, _ = env.step(1)
    (t,) = seen
    assert isinstance(t, Transition) and t.action == 1 and t.terminated == terminated and t.truncated == truncated
    np.testing.assert_array_equal(t.obs, obs)
    np.testing.assert_array_equal(t.next_obs, next_obs)
    env.step(0)
    np.testing.assert_array_equal(seen[1].obs, next_obs)  # the next step starts where this one ended


def test_seeding_is_explicit_and_reproducible():
    def noised(seed, reset_seed):
        env = _wrapped({"q": np.array([0.0, 10.0])}, seed=seed, config=ASRNConfig(calibration=10, n_bins=2))
        env.reset(seed=reset_seed)
        return [r for *_, r, _ in _q_learning(env, 200)[1]]

    assert noised(0, 1) == noised(0, 1)
    assert noised(None, 1) == noised(None, 1)  # seeded from reset(seed=...)
    assert noised(None, 1) != noised(None, 2)
    assert noised(5, 1) != noised(6, 1)


def test_bad_arguments_and_values_are_named():
    with pytest.raises(ValueError, match="update_size must be a function of the transition"):
        ASRNReward(_bandit(), update_size=0.3)
    with pytest.raises(ValueError, match="config must be an asrn.scheme.ASRNConfig"):
        ASRNReward(_bandit(), lambda t: 0.0, config={"calibration": 10})
    for bad, message in ((-1.0, "a finite number >= 0"), (float("nan"), "a finite number >= 0"), ("big", "a number")):
        env = ASRNReward(_bandit(), lambda t, bad=bad: bad, seed=0)
        env.reset(seed=0)
        with pytest.raises(ValueError, match=f"update_size must return {message}"):
            env.step(0)


def test_short_path_and_stacking():
    import asrn.wrappers

    assert asrn.wrappers.ASRNReward is ASRNReward and asrn.wrappers.UniformRewardNoise is UniformRewardNoise
    stacked = UniformRewardNoise(ASRNReward(_bandit(), lambda t: 0.1, CONFIG, seed=0), sigma=0.1, seed=0)
    stacked.reset(seed=0)
    assert np.isfinite(stacked.step(0)[1])
