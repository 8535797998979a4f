"""The JAX DQN: a vmapped seed equals the seed alone, determinism, the condition as data, ASRN's
calibration counts and boundary, learning the deterministic consultant, refusals."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

jax = pytest.importorskip("jax")
pytest.importorskip("flax")
pytest.importorskip("optax")
import jax.numpy as jnp  # noqa: E402

from asrn.jax import dqn, envs, scheme, seeding  # noqa: E402


def make_train(*args: Any):
    return dqn.make_train(*args, compiler_options=FAST_COMPILE)


# A lower LLVM optimisation level halves the compile of these tiny runs (their run time is nothing).
FAST_COMPILE = {"xla_backend_optimization_level": 0}


def bandit(**kwargs: Any):
    env = envs.DeepBandit(**kwargs)
    return env, env.default_params


def conditions(*names: str) -> scheme.NoiseParams:
    """NoiseParams with one row per name (leaves f32[len(names)])."""
    return scheme.stack_noise_params([scheme.noise_params(n) for n in names])


def take(tree: Any, i: int) -> Any:
    return jax.tree_util.tree_map(lambda x: x[i], tree)


# Tiny runs (one hidden layer: a shorter compile): 400 steps, learning from step 100, one gradient
# step every 4 steps (75 updates).
TINY = dqn.DQNConfig(
    steps=400,
    learning_starts=100,
    buffer_size=300,
    target_update_interval=50,
    net_width=16,
    net_depth=1,
    curve_points=8,
)
K = 200  # ASRN's calibration, in learned transitions (75 updates x 32 = 2400 replayed samples)


@pytest.fixture(scope="module")
def tiny_train():
    env, params = bandit()
    return make_train(TINY, env, params, scheme.SchemeParams(calibration=K))


@pytest.fixture(scope="module")
def tiny_runs(tiny_train):
    keys = seeding.seed_keys(np.array([3, 5, 7, 5]))
    noise = conditions("asrn", "asrn", "asrn", "none")
    together = jax.device_get(tiny_train(keys, noise))
    alone = jax.device_get(tiny_train(seeding.seed_keys(np.array([5])), conditions("asrn")))
    return together, alone


def test_a_vmapped_seed_equals_the_seed_alone(tiny_runs):
    together, alone = tiny_runs
    one, solo = take(together, 1), take(alone, 0)
    np.testing.assert_array_equal(one.td_count, solo.td_count)  # the same actions were learned from
    for a, b in zip(jax.tree_util.tree_leaves(one.params), jax.tree_util.tree_leaves(solo.params), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(one.episode_returns, solo.episode_returns, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(one.td_interesting, solo.td_interesting, rtol=1e-3, atol=1e-4)
    assert int(one.scheme.n_noised) == int(solo.scheme.n_noised)


def test_same_seed_same_numbers_and_seeds_differ(tiny_train, tiny_runs):
    together, _ = tiny_runs
    again = jax.device_get(
        tiny_train(seeding.seed_keys(np.array([3, 5, 7, 5])), conditions("asrn", "asrn", "asrn", "none"))
    )
    for a, b in zip(jax.tree_util.tree_leaves(together), jax.tree_util.tree_leaves(again), strict=True):
        np.testing.assert_array_equal(a, b)
    p3, p7 = take(together.params, 0), take(together.params, 2)
    assert not np.allclose(jax.tree_util.tree_leaves(p3)[0], jax.tree_util.tree_leaves(p7)[0])


def test_the_condition_is_data(tiny_runs):
    together, _ = tiny_runs
    asrn_run, none_run = take(together, 1), take(together, 3)  # seed 5 under asrn and under none
    assert float(none_run.scheme.noise_sq_sum) == 0.0
    assert float(asrn_run.scheme.noise_sq_sum) > 0.0
    # Until the first noised reward both runs are the same run: same actions in the first stretch.
    np.testing.assert_array_equal(asrn_run.td_count[:, 0], none_run.td_count[:, 0])
    assert not np.allclose(
        jax.tree_util.tree_leaves(asrn_run.params)[-1], jax.tree_util.tree_leaves(none_run.params)[-1]
    )


def test_scale_zero_is_no_asrn_at_all(tiny_runs):
    env, params = bandit()
    plain = jax.device_get(make_train(TINY, env, params, None)(seeding.seed_keys(np.array([5])), conditions("none")))
    none_run, plain_run = take(tiny_runs[0], 3), take(plain, 0)
    assert plain_run.scheme is None
    np.testing.assert_array_equal(none_run.td_count, plain_run.td_count)
    for a, b in zip(
        jax.tree_util.tree_leaves(none_run.params), jax.tree_util.tree_leaves(plain_run.params), strict=True
    ):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)


def test_replay_calibration_counts_learned_samples(tiny_runs):
    run = take(tiny_runs[0], 0)
    learned = TINY.learned_transitions()
    assert learned == TINY.n_updates * TINY.batch_size == 75 * 32
    assert int(run.td_count.sum()) == learned
    # K recorded un-noised, the (K+1)-th passes unchanged, every later one is noised.
    assert int(run.scheme.n_noised) == learned - K - 1
    assert bool(run.scheme.fitted)


def test_store_calibration_boundary():
    """Store-time noise: the transitions stored after learning_starts are the learned ones; with K
    two fewer than them, K are recorded, one passes at the fit, exactly one is noised."""
    cfg = dqn.DQNConfig(**{**TINY.to_dict(), "noise_timing": "store"})
    assert cfg.learned_transitions() == TINY.steps - TINY.learning_starts == 300
    env, params = bandit()
    k = cfg.learned_transitions() - 2
    out = make_train(cfg, env, params, scheme.SchemeParams(calibration=k))(
        seeding.seed_keys(np.array([0])), conditions("asrn")
    )
    assert int(out.scheme.n_noised[0]) == 1
    assert bool(out.scheme.fitted[0])


def test_cartpole_runs_unchanged():
    gymnax = pytest.importorskip("gymnax")
    env, params = gymnax.make("CartPole-v1")
    cfg = dqn.DQNConfig(steps=400, learning_starts=100, buffer_size=300, net_width=16, net_depth=1, curve_points=4)
    out = make_train(cfg, env, params, None)(seeding.seed_keys(np.array([0, 1])), conditions("none", "none"))
    assert out.episode_returns.shape == (2, 4)
    assert np.isfinite(np.asarray(out.episode_returns[:, 0])).all()
    assert np.isnan(np.asarray(out.td_boring)).all()  # no boring/interesting choice in CartPole
    actions = dqn.greedy_actions(cfg, take(out.params, 0), jnp.zeros((3, 4)))
    assert actions.shape == (3,) and actions.dtype == jnp.int32


def test_learns_the_deterministic_consultant():
    """The sanity check of the consultant's settings: with sigma_interesting = 0 the plain DQN
    prefers the interesting choice on most seeds at the default budget (it can fail)."""
    env, params = bandit(sigma_interesting=0.0)
    cfg = dqn.DQNConfig()
    seeds = np.arange(8)
    out = make_train(cfg, env, params, None)(seeding.seed_keys(seeds), conditions(*["none"] * len(seeds)))
    obs = envs.sample_obs(jax.random.key(123), params, 500)
    scores = [
        float(jnp.mean(dqn.greedy_actions(cfg, take(out.params, i), obs) == envs.INTERESTING))
        for i in range(len(seeds))
    ]
    assert sum(s > 0.5 for s in scores) >= 6, scores


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"steps": 402}, "multiple of train_freq"),
        ({"learning_starts": 6000}, "learning_starts must be < steps"),
        ({"noise_timing": "later"}, "noise_timing must be one of"),
        ({"learning_rate": 0.0}, "learning_rate"),
        ({"batch_size": 2.0}, "batch_size must be an integer"),
        ({"exploration_fraction": 1.5}, "exploration_fraction"),
        ({"curve_points": 0}, "curve_points"),
    ],
)
def test_bad_config_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        dqn.DQNConfig(**kwargs)


def test_bad_call_refused(tiny_train):
    env, params = bandit()
    with pytest.raises(ValueError, match="SchemeParams"):
        dqn.make_train(TINY, env, params, scheme="asrn")
    with pytest.raises(ValueError, match="one value per seed"):
        tiny_train(seeding.seed_keys(np.array([0, 1])), conditions("asrn"))


def test_allocation_controls_place_the_noise_by_action():
    """oracle-boring with the boring action marked puts every bit of its noise on that action and
    none on the interesting one; with no action marked it noises nothing; inverted noises both."""
    env, params = bandit()
    marked = dqn.DQNConfig(**{**TINY.to_dict(), "marked_action": envs.BORING})
    train = make_train(marked, env, params, scheme.SchemeParams(calibration=K))
    noise = scheme.stack_noise_params(
        [scheme.noise_params("oracle-boring", 1.0, 2.0), scheme.noise_params("inverted"), scheme.noise_params("asrn")]
    )
    out = jax.device_get(train(seeding.seed_keys(np.array([4, 4, 4])), noise))
    oracle, inverted, asrn_run = (np.asarray(out.noise_sq_by_action[i]) for i in range(3))
    assert oracle[envs.BORING] > 0 and oracle[envs.INTERESTING] == 0
    assert (inverted > 0).all() and (asrn_run > 0).all()
    assert not np.array_equal(inverted, asrn_run)
    unmarked = make_train(TINY, env, params, scheme.SchemeParams(calibration=K))
    out = jax.device_get(
        unmarked(
            seeding.seed_keys(np.array([4])), scheme.stack_noise_params([scheme.noise_params("oracle-boring", 1, 2)])
        )
    )
    assert float(np.asarray(out.noise_sq_by_action).sum()) == 0.0


def test_mse_loss_is_another_learner():
    env, params = bandit()
    keys, noise = seeding.seed_keys(np.array([2])), conditions("none")
    huber = jax.device_get(make_train(TINY, env, params, None)(keys, noise))
    mse = jax.device_get(make_train(dqn.DQNConfig(**{**TINY.to_dict(), "loss": "mse"}), env, params, None)(keys, noise))
    # the same actions until the first gradient step, other parameters after
    np.testing.assert_array_equal(huber.td_count[:, :, 0], mse.td_count[:, :, 0])
    assert not np.allclose(jax.tree_util.tree_leaves(huber.params)[-1], jax.tree_util.tree_leaves(mse.params)[-1])
    assert all(np.isfinite(leaf).all() for leaf in jax.tree_util.tree_leaves(mse.params))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"loss": "l1"}, "loss must be one of"),
        ({"marked_action": -2}, "marked_action"),
        ({"marked_action": 0.5}, "marked_action"),
    ],
)
def test_bad_loss_or_marked_action_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        dqn.DQNConfig(**kwargs)


def test_marked_action_beyond_the_actions_refused():
    env, params = bandit()
    with pytest.raises(ValueError, match="marked_action must be < the environment's 2 actions"):
        dqn.make_train(dqn.DQNConfig(**{**TINY.to_dict(), "marked_action": 2}), env, params, None)
