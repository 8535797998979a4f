"""asrn.jax.evaluate: its episodes equal a plain Python loop over env.step with the documented
keys, the step guard, the random policy's return, refusals in the caller's terms."""

from __future__ import annotations

import numpy as np
import pytest

jax = pytest.importorskip("jax")
gymnax = pytest.importorskip("gymnax")
import jax.numpy as jnp  # noqa: E402

from asrn.jax import dqn, evaluate, seeding  # noqa: E402


@pytest.fixture(scope="module")
def cartpole():
    return gymnax.make("CartPole-v1")


def angle_policy(policy, obs, key):
    """Push the cart towards the side the pole leans to (a fixed policy that lasts ~40 steps)."""
    return (obs[2] > 0).astype(jnp.int32)


def loop_returns(env, params, act, key, episodes, max_steps):
    """The documented episodes of one seed, step by step in Python."""
    step = jax.jit(env.step)
    out = []
    for e in range(episodes):
        k_reset, k_env, k_act = jax.random.split(jax.random.fold_in(key, e), 3)
        obs, state = env.reset(k_reset, params)
        ret, t = 0.0, 0
        while t < max_steps:
            action = int(act(None, jnp.asarray(obs, jnp.float32), jax.random.fold_in(k_act, t)))
            obs, state, reward, terminated, truncated, _ = step(jax.random.fold_in(k_env, t), state, action, params)
            ret += float(reward)
            t += 1
            if bool(terminated) or bool(truncated):
                break
        out.append(ret)
    return np.array(out, dtype=np.float32)


def test_episodes_equal_a_python_loop(cartpole):
    env, params = cartpole
    keys = seeding.seed_keys([3, 11])
    got = np.asarray(evaluate.evaluate_policy(angle_policy, env, params, None, keys, episodes=3))
    assert got.shape == (2, 3)
    for i in range(2):
        np.testing.assert_array_equal(got[i], loop_returns(env, params, angle_policy, keys[i], 3, 500))
    assert (got > 15).all() and len(np.unique(got)) > 1  # not a degenerate policy: real, differing episodes


def test_random_return_is_the_uniform_policys(cartpole):
    env, params = cartpole
    key = jax.random.key(5)
    got = evaluate.random_return(env, params, key, episodes=4)

    def uniform(policy, obs, k):
        return jax.random.randint(k, (), 0, 2)

    expected = loop_returns(env, params, uniform, key, 4, 500).mean()
    assert got == pytest.approx(float(expected), rel=1e-6)
    many = evaluate.random_return(env, params, jax.random.key(0), episodes=200)
    assert 15 < many < 35  # CartPole's random policy: about 22 steps


def test_the_step_guard_cuts_an_episode(cartpole):
    env, params = cartpole
    keys = seeding.seed_keys([0, 1])
    always_left = lambda policy, obs, key: jnp.int32(0)  # noqa: E731
    full = np.asarray(evaluate.evaluate_policy(always_left, env, params, None, keys, episodes=2))
    cut = np.asarray(evaluate.evaluate_policy(always_left, env, params, None, keys, episodes=2, max_steps=5))
    assert (full > 5).all() and (full < 20).all()  # pushing one way falls in about 10 steps
    np.testing.assert_array_equal(cut, 5.0)
    assert evaluate.default_max_steps(env, params) == 500


def test_bad_inputs_refused(cartpole):
    gymnasium = pytest.importorskip("gymnasium")
    env, params = cartpole
    keys = seeding.seed_keys([0])
    with pytest.raises(TypeError, match="gymnax environment"):
        evaluate.random_return(gymnasium.make("CartPole-v1"), params, jax.random.key(0))
    with pytest.raises(TypeError, match="typed jax.random keys"):
        evaluate.evaluate_policy(angle_policy, env, params, None, np.array([0, 1]))
    with pytest.raises(TypeError, match="one typed jax.random key"):
        evaluate.random_return(env, params, 0)
    with pytest.raises(ValueError, match="episodes"):
        evaluate.evaluate_policy(angle_policy, env, params, None, keys, episodes=0)
    with pytest.raises(ValueError, match="DQNConfig or"):
        evaluate.make_evaluate(object(), env, params)
    with pytest.raises(TypeError, match="TrainOutput"):
        evaluate.evaluate(dqn.DQNConfig(), env, params, {"w": 1}, keys)
    with pytest.raises(ValueError, match="max_steps"):
        evaluate.default_max_steps(object(), object())
