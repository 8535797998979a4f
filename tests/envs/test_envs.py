"""Every registered env passes gymnasium's checker, is deterministic under reset(seed) and pickles."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from asrn.envs import ENV_IDS, BanditArms, TwoArmedBanditEnv, VectorBandit


def _rollout(env: gym.Env, seed: int, n: int = 30) -> list:
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [np.asarray(obs).tolist()]
    for _ in range(n):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        out.append((np.asarray(obs).tolist(), float(reward), terminated, truncated))
        if terminated or truncated:
            obs, _ = env.reset()
    return out


def test_ids_are_registered():
    assert "asrn/TwoArmedBandit-v0" in ENV_IDS and "asrn/BrokenArmedBandit-v0" in ENV_IDS


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_check_env(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_rollout(env_id):
    assert _rollout(gym.make(env_id), 3) == _rollout(gym.make(env_id), 3)
    assert _rollout(gym.make(env_id), 3) != _rollout(gym.make(env_id), 4)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickle_round_trip_keeps_the_stream(env_id):
    env = gym.make(env_id).unwrapped
    env.reset(seed=5)
    clone = pickle.loads(pickle.dumps(env))
    for action in [0, 1, 1, 0]:
        mine, theirs = env.step(action)[:4], clone.step(action)[:4]
        assert [np.asarray(x).tolist() for x in mine] == [np.asarray(x).tolist() for x in theirs]


def test_broken_arm_is_deterministic_and_right_arm_has_its_moments():
    env = TwoArmedBanditEnv(mu_left=0.0, sigma_left=0.0, mu_right=1.0, sigma_right=2.0)
    env.reset(seed=0)
    assert {env.step(0)[1] for _ in range(20)} == {0.0}
    rewards = np.array([env.step(1)[1] for _ in range(20000)])
    assert abs(rewards.mean() - 1.0) < 5 * 2.0 / np.sqrt(20000)
    assert abs(rewards.std() - 2.0) < 0.05


def test_truncation_after_max_pulls():
    env = TwoArmedBanditEnv(max_pulls=3)
    env.reset(seed=0)
    assert [env.step(1)[3] for _ in range(3)] == [False, False, True]


def test_bad_env_arguments():
    with pytest.raises(ValueError, match="sigma_left must be a finite real number >= 0"):
        TwoArmedBanditEnv(sigma_left=-1.0)
    with pytest.raises(ValueError, match="max_pulls must be an integer >= 1"):
        TwoArmedBanditEnv(max_pulls=0)
    env = TwoArmedBanditEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be 0"):
        env.step(2)


def test_vector_bandit_matches_the_env_for_one_agent():
    arms = BanditArms(0.0, 0.5, 1.0, 7.0)
    env = TwoArmedBanditEnv(0.0, 0.5, 1.0, 7.0)
    env.reset(seed=12)
    vec = VectorBandit(1, arms, np.random.default_rng(12))
    for action in [0, 1, 1, 0, 1]:
        assert vec.pull(np.array([action]))[0] == env.step(action)[1]
    with pytest.raises(ValueError, match="actions must have shape"):
        vec.pull(np.array([0, 1]))
