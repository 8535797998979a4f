"""The reward wrappers of asrn.jax.wrappers: bsuite's noise and scale, the env's own draws unchanged."""

from __future__ import annotations

import numpy as np
import pytest

jax = pytest.importorskip("jax")
gymnax = pytest.importorskip("gymnax")

from asrn.jax.wrappers import RewardNoise, RewardScale  # noqa: E402


def _rollout(env, params, steps: int, seed: int = 0):
    """Observations, rewards and dones of a fixed action sequence."""
    jnp = jax.numpy
    obs, state = env.reset(jax.random.key(seed), params)
    actions = np.random.default_rng(seed).integers(0, env.action_space(params).n, steps)
    step = jax.jit(env.step)
    out_obs, rewards, dones, raws = [], [], [], []
    for t, a in enumerate(actions):
        out = step(jax.random.fold_in(jax.random.key(seed + 1), t), state, jnp.int32(a), params)
        obs, state, reward = out[0], out[1], out[2]
        out_obs.append(np.asarray(obs))
        rewards.append(float(reward))
        dones.append(bool(out[3]))
        raws.append(float(out[-1].get("raw_reward", reward)))
    return np.array(out_obs), np.array(rewards), np.array(dones), np.array(raws)


def test_scale_multiplies_every_reward_and_keeps_the_env_draws():
    env, params = gymnax.make("Catch-bsuite")
    base = _rollout(env, params, 300)
    scaled = _rollout(RewardScale(env, 100.0), params, 300)
    np.testing.assert_array_equal(scaled[0], base[0])  # same observations: the env's draws are its own
    np.testing.assert_array_equal(scaled[2], base[2])
    np.testing.assert_allclose(scaled[1], 100.0 * base[1], rtol=1e-6)
    np.testing.assert_array_equal(scaled[3], base[1])  # the raw reward kept in info
    assert np.any(base[1] != 0)


def test_noise_is_zero_mean_with_the_scale_asked_for():
    env, params = gymnax.make("CartPole-v1")
    base = _rollout(env, params, 2000)
    noisy = _rollout(RewardNoise(env, 10.0), params, 2000)
    np.testing.assert_array_equal(noisy[0], base[0])
    added = noisy[1] - base[1]
    # 2000 draws of Normal(0, 10^2): the mean within 4 standard errors, the std within 10%.
    assert abs(added.mean()) < 4 * 10.0 / np.sqrt(2000)
    assert 9.0 < added.std() < 11.0
    assert len(np.unique(added)) == 2000


def test_noise_depends_on_the_step_key_only():
    env, params = gymnax.make("CartPole-v1")
    a = _rollout(RewardNoise(env, 1.0), params, 50, seed=3)
    b = _rollout(RewardNoise(env, 1.0), params, 50, seed=3)
    c = _rollout(RewardNoise(env, 1.0), params, 50, seed=4)
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[1] - a[3], c[1] - c[3])


def test_wrappers_refuse_bad_input():
    env, _ = gymnax.make("Catch-bsuite")
    with pytest.raises(ValueError, match="reward_scale"):
        RewardScale(env, 0.0)
    with pytest.raises(ValueError, match="noise_scale"):
        RewardNoise(env, -1.0)
    with pytest.raises(TypeError, match="gymnax-interface"):
        RewardNoise(object(), 1.0)
    assert RewardScale(RewardNoise(env, 1.0), 2.0).unwrapped is env


def test_end_is_terminal_turns_a_time_limit_into_a_termination():
    from asrn.jax.wrappers import EndIsTerminal

    env, params = gymnax.make("DiscountingChain-bsuite")
    wrapped = EndIsTerminal(env)
    _, state = env.reset(jax.random.key(0), params)
    _, wstate = wrapped.reset(jax.random.key(0), params)
    step, wstep = jax.jit(env.step), jax.jit(wrapped.step)
    ends = 0
    for t in range(2 * int(params.max_steps_in_episode)):
        k = jax.random.key(t)
        out, wout = step(k, state, 0, params), wstep(k, wstate, 0, params)
        state, wstate = out[1], wout[1]
        assert float(out[2]) == float(wout[2])
        assert bool(wout[3]) == bool(out[3] or out[4]) and not bool(wout[4])
        ends += bool(out[4]) and not bool(out[3])
    assert ends == 2  # the port ends its episodes by truncation, twice in 200 steps
