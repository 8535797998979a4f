"""The uniform reward-noise wrapper and the deep bandits, discrete and continuous."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import asrn.envs  # noqa: F401  (registers the ids)
from asrn.envs.deep_bandit import BORING, INTERESTING, ContinuousDeepBanditEnv, DeepBanditEnv
from asrn.envs.wrappers import UniformRewardNoise

# --------------------------------------------------------------------------------------------
# UniformRewardNoise
# --------------------------------------------------------------------------------------------


def _trace(env: gym.Env, seed: int, n: int = 300) -> tuple[list, list]:
    obs, _ = env.reset(seed=seed)
    actions = np.random.default_rng(99).integers(0, 2, size=n)
    trace, rewards = [obs.tolist()], []
    for a in actions:
        obs, r, term, trunc, _ = env.step(int(a))
        trace.append((obs.tolist(), term, trunc))
        rewards.append(r)
        if term or trunc:
            obs, _ = env.reset()
    return trace, rewards


def test_uniform_wrapper_leaves_the_env_stream_untouched():
    plain = DeepBanditEnv(episode_length=50)
    wrapped_inner = DeepBanditEnv(episode_length=50)
    wrapped = UniformRewardNoise(wrapped_inner, sigma=0.1)
    trace_plain, r_plain = _trace(plain, 5)
    trace_wrapped, r_wrapped = _trace(wrapped, 5)
    assert trace_plain == trace_wrapped  # every observation and episode end
    # ... and the env's generator is exactly where the unwrapped one is.
    assert plain.np_random.bit_generator.state == wrapped_inner.np_random.bit_generator.state
    noise = np.array(r_wrapped) - np.array(r_plain)
    assert np.all(noise != 0)
    assert abs(noise.std() - 0.1) < 0.02 and abs(noise.mean()) < 0.03


def test_uniform_wrapper_seeding():
    def rewards(env, seed):
        return _trace(env, seed, n=20)[1]

    a = rewards(UniformRewardNoise(DeepBanditEnv(sigma_interesting=0.0), sigma=1.0), 1)
    b = rewards(UniformRewardNoise(DeepBanditEnv(sigma_interesting=0.0), sigma=1.0), 1)
    c = rewards(UniformRewardNoise(DeepBanditEnv(sigma_interesting=0.0), sigma=1.0), 2)
    assert a == b and a != c
    # An explicit seed fixes the wrapper's stream whatever reset() is seeded with.
    d = rewards(UniformRewardNoise(DeepBanditEnv(sigma_interesting=0.0), sigma=1.0, seed=4), 1)
    e = rewards(UniformRewardNoise(DeepBanditEnv(sigma_interesting=0.0), sigma=1.0, seed=4), 2)
    env_part = np.array(_trace(DeepBanditEnv(sigma_interesting=0.0), 1, n=20)[1])
    np.testing.assert_allclose(np.array(d) - env_part, np.array(e) - env_part)
    with pytest.raises(ValueError, match="sigma"):
        UniformRewardNoise(DeepBanditEnv(), sigma=-1.0)


# --------------------------------------------------------------------------------------------
# DeepBanditEnv
# --------------------------------------------------------------------------------------------


def test_deep_bandit_passes_check_env_and_is_registered():
    check_env(gym.make("asrn/DeepBandit-v0").unwrapped, skip_render_check=True)
    assert "asrn/DeepBandit-v0" in asrn.envs.ENV_IDS


def test_deep_bandit_rewards_and_episode_end():
    env = DeepBanditEnv(n_features=4, mu_boring=0.25, mu_interesting=1.0, sigma_interesting=3.0, episode_length=7)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4,) and obs.dtype == np.float32
    boring, interesting, observations = [], [], [obs]
    for t in range(1, 4001):
        a = BORING if t % 2 else INTERESTING
        obs, r, term, trunc, info = env.step(a)
        (interesting if info["interesting"] else boring).append(r)
        observations.append(obs)
        assert not term and trunc == (t % 7 == 0)
        if trunc:
            obs, _ = env.reset()
    assert set(boring) == {0.25}
    # 2000 draws: the standard error of the mean is 3 / sqrt(2000) = 0.07; allow 4 of them.
    assert abs(np.mean(interesting) - 1.0) < 0.27 and abs(np.std(interesting) - 3.0) < 0.2
    assert np.unique(np.round(np.array(observations), 6), axis=0).shape[0] == len(observations)
    with pytest.raises(ValueError, match="action"):
        env.step(2)
    with pytest.raises(ValueError, match="sigma_interesting"):
        DeepBanditEnv(sigma_interesting=-1.0)


# --------------------------------------------------------------------------------------------
# ContinuousDeepBanditEnv
# --------------------------------------------------------------------------------------------


def test_continuous_deep_bandit_passes_check_env_and_is_registered():
    env = gym.make("asrn/ContinuousDeepBandit-v0")
    check_env(env.unwrapped, skip_render_check=True)
    assert "asrn/ContinuousDeepBandit-v0" in asrn.envs.ENV_IDS
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)


def test_continuous_deep_bandit_halves_pay_their_arms():
    env = ContinuousDeepBanditEnv(n_features=3, mu_interesting=2.0, sigma_interesting=4.0, episode_length=5)
    env.reset(seed=1)
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, size=4000).astype(np.float32)
    actions[:4] = [0.0, -0.0, -1e-7, 1.0]  # the boundary belongs to the interesting half
    boring, interesting = [], []
    for t, x in enumerate(actions, start=1):
        obs, r, term, trunc, info = env.step(np.array([x]))
        assert obs.shape == (3,) and not term and trunc == (t % 5 == 0)
        assert info["interesting"] == (x >= 0.0)
        (interesting if info["interesting"] else boring).append(r)
        if trunc:
            env.reset()
    assert set(boring) == {0.0}
    n = len(interesting)
    assert abs(np.mean(interesting) - 2.0) < 4 * 4.0 / np.sqrt(n) and abs(np.std(interesting) - 4.0) < 0.25
    # Plain floats and 0-d arrays of any float dtype are actions too.
    assert env.step(-0.5)[4]["interesting"] is False and env.step(np.float64(0.5))[4]["interesting"] is True


@pytest.mark.parametrize("bad", [1.5, -1.01, np.nan, np.inf, [0.1, 0.2], np.zeros((1, 1)), "x", None])
def test_continuous_deep_bandit_refuses_bad_actions(bad):
    env = ContinuousDeepBanditEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)


def test_continuous_and_discrete_bandits_draw_the_same_numbers():
    # Same seed, same choices: the two envs produce the same observations and rewards.
    disc, cont = DeepBanditEnv(episode_length=9), ContinuousDeepBanditEnv(episode_length=9)
    o1, _ = disc.reset(seed=3)
    o2, _ = cont.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)
    for a in np.random.default_rng(1).integers(0, 2, size=50):
        s1 = disc.step(int(a))
        s2 = cont.step(np.array([0.5 if a == INTERESTING else -0.5], dtype=np.float32))
        np.testing.assert_array_equal(s1[0], s2[0])
        assert s1[1:4] == s2[1:4]
        if s1[3]:
            disc.reset()
            cont.reset()


def test_continuous_deep_bandit_arguments_are_checked():
    with pytest.raises(ValueError, match="sigma_interesting"):
        ContinuousDeepBanditEnv(sigma_interesting=-1.0)
    with pytest.raises(ValueError, match="n_features"):
        ContinuousDeepBanditEnv(n_features=0)
