"""The JAX PPO: a vmapped seed equals the seed alone, determinism, the condition as data, ASRN's
calibration counts (rollout transitions from the second rollout on), GAE by hand, refusals."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

jax = pytest.importorskip("jax")
pytest.importorskip("flax")
pytest.importorskip("optax")
import jax.numpy as jnp  # noqa: E402

from asrn.jax import envs, ppo, scheme, seeding  # noqa: E402

FAST_COMPILE = {"xla_backend_optimization_level": 0}
"""A lower LLVM optimisation level halves the compile of these tiny runs (their run time is nothing)."""


def make_train(*args: Any):
    return ppo.make_train(*args, compiler_options=FAST_COMPILE)


def conditions(*names: str) -> scheme.NoiseParams:
    return scheme.stack_noise_params([scheme.noise_params(n) for n in names])


def take(tree: Any, i: int) -> Any:
    return jax.tree_util.tree_map(lambda x: x[i], tree)


def leaves(tree: Any) -> list[np.ndarray]:
    return [np.asarray(x) for x in jax.tree_util.tree_leaves(tree)]


# Tiny runs (one hidden layer: a shorter compile): 8 rollouts of 64 steps, 2 epochs of 2 minibatches.
TINY = ppo.PPOConfig(steps=512, n_steps=64, batch_size=32, n_epochs=2, net_width=16, net_depth=1, curve_points=8)
K = 100  # ASRN's calibration: the fit falls inside the third rollout (transitions 64..511 are learned)


@pytest.fixture(scope="module")
def tiny_train():
    env = envs.DeepBandit()
    return make_train(TINY, env, env.default_params, scheme.SchemeParams(calibration=K))


@pytest.fixture(scope="module")
def tiny_runs(tiny_train):
    together = jax.device_get(tiny_train(seeding.seed_keys(np.array([3, 5, 5])), conditions("asrn", "asrn", "none")))
    alone = jax.device_get(tiny_train(seeding.seed_keys(np.array([5])), conditions("asrn")))
    return together, alone


def test_a_vmapped_seed_equals_the_seed_alone(tiny_runs):
    together, alone = tiny_runs
    one, solo = take(together, 1), take(alone, 0)
    np.testing.assert_array_equal(one.td_count, solo.td_count)  # the same actions
    for a, b in zip(leaves(one.params), leaves(solo.params), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(one.td_boring, solo.td_boring, rtol=1e-3, atol=1e-4)
    assert int(one.scheme.n_noised) == int(solo.scheme.n_noised)


def test_same_seed_same_numbers(tiny_train, tiny_runs):
    again = jax.device_get(tiny_train(seeding.seed_keys(np.array([3, 5, 5])), conditions("asrn", "asrn", "none")))
    for a, b in zip(leaves(tiny_runs[0]), leaves(again), strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.allclose(leaves(take(again.params, 0))[0], leaves(take(again.params, 1))[0])


def test_calibration_counts_rollout_transitions_from_the_second_rollout(tiny_runs):
    run = take(tiny_runs[0], 0)
    assert TINY.learned_transitions() == TINY.steps - TINY.n_steps == 448
    assert int(run.td_count.sum()) == TINY.steps  # every transition is learned from, the first rollout's too
    # K recorded, the (K+1)-th passes, the rest noised: had the first rollout counted, 64 more.
    assert int(run.scheme.n_noised) == TINY.learned_transitions() - K - 1
    assert bool(run.scheme.fitted)


def test_the_condition_is_data_and_scale_zero_is_no_asrn(tiny_runs):
    env = envs.DeepBandit()
    asrn_run, none_run = take(tiny_runs[0], 1), take(tiny_runs[0], 2)  # seed 5 under asrn and none
    assert float(none_run.scheme.noise_sq_sum) == 0.0 < float(asrn_run.scheme.noise_sq_sum)
    np.testing.assert_array_equal(asrn_run.td_count[:, :2], none_run.td_count[:, :2])  # the same until the fit
    assert not np.allclose(leaves(asrn_run.params)[-1], leaves(none_run.params)[-1])
    plain = take(
        jax.device_get(make_train(TINY, env, env.default_params, None)(seeding.seed_keys([5]), conditions("none"))), 0
    )
    assert plain.scheme is None
    np.testing.assert_array_equal(none_run.td_count, plain.td_count)
    for a, b in zip(leaves(none_run.params), leaves(plain.params), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)


def test_gae_by_hand():
    cfg = ppo.PPOConfig(gamma=0.5, gae_lambda=0.5)
    r = jnp.array([1.0, 2.0, 3.0])
    v = jnp.array([0.5, 1.0, 2.0])
    done = jnp.array([0.0, 1.0, 0.0])
    adv, ret = ppo.gae(cfg, r, v, done, jnp.float32(4.0))
    d2 = 3.0 + 0.5 * 4.0 - 2.0  # 3.0
    d1 = 2.0 - 1.0  # the episode ended: no bootstrap, no carry
    d0 = 1.0 + 0.5 * 1.0 - 0.5  # 1.0
    expected = np.array([d0 + 0.25 * d1, d1, d2])
    np.testing.assert_allclose(adv, expected, rtol=1e-6)
    np.testing.assert_allclose(ret, expected + np.asarray(v), rtol=1e-6)


def test_cartpole_runs_unchanged():
    gymnax = pytest.importorskip("gymnax")
    env, params = gymnax.make("CartPole-v1")
    out = make_train(TINY, env, params, None)(seeding.seed_keys([0, 1]), conditions("none", "none"))
    returns = np.asarray(out.episode_returns)
    assert returns.shape == (2, 8) and np.isfinite(returns[:, 0]).all() and (returns[:, 0] >= 1).all()
    assert np.isnan(np.asarray(out.td_interesting)).all()
    assert ppo.greedy_actions(TINY, take(out.params, 0), jnp.zeros((5, 4))).shape == (5,)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"steps": 1000}, "multiple of n_steps"),
        ({"batch_size": 100}, "batch_size must divide n_steps"),
        ({"clip_range": 0.0}, "clip_range"),
        ({"n_epochs": 0}, "n_epochs"),
        ({"gae_lambda": 1.5}, "gae_lambda"),
        ({"normalize_advantage": 1}, "normalize_advantage must be a bool"),
    ],
)
def test_bad_config_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ppo.PPOConfig(**kwargs)


def test_bad_call_refused(tiny_train):
    env = envs.DeepBandit()
    with pytest.raises(ValueError, match="PPOConfig"):
        ppo.make_train(object(), env, env.default_params)
    with pytest.raises(ValueError, match="one value per seed"):
        tiny_train(seeding.seed_keys([0, 1, 2]), conditions("asrn"))
