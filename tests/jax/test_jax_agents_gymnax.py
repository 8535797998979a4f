"""The JAX DQN and PPO on gymnax tasks other than the deep bandit: they learn CartPole at a small
budget, a seed alone equals the same seed among four (ASRN, the per-action noise logs and PPO's
normaliser included), DQN's gradient steps are one scan whatever their number, the convolution
torso on MinAtar, the evaluation of a trained policy equals a Python loop, refusals."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

jax = pytest.importorskip("jax")
gymnax = pytest.importorskip("gymnax")
import jax.numpy as jnp  # noqa: E402

from asrn.jax import dqn, evaluate, ppo, scheme, seeding  # noqa: E402

FAST = {"xla_backend_optimization_level": 0}
"""A lower LLVM optimisation level halves the compile of these small runs."""


def conditions(*names: str) -> scheme.NoiseParams:
    return scheme.stack_noise_params([scheme.noise_params(n) for n in names])


def take(tree: Any, i: int) -> Any:
    return jax.tree_util.tree_map(lambda x: x[i], tree)


def leaves(tree: Any) -> list[np.ndarray]:
    return [np.asarray(x) for x in jax.tree_util.tree_leaves(tree)]


def greedy_loop(env, params, act, key, episodes):
    """Episodes of a deterministic ``act(obs)`` with evaluate's keys, step by step in Python."""
    step = jax.jit(env.step)
    out = []
    for e in range(episodes):
        k_reset, k_env, _ = jax.random.split(jax.random.fold_in(key, e), 3)
        obs, state = env.reset(k_reset, params)
        ret, t, done = 0.0, 0, False
        while not done and t < params.max_steps_in_episode:
            obs, state, reward, terminated, truncated, _ = step(jax.random.fold_in(k_env, t), state, act(obs), params)
            ret, t, done = ret + float(reward), t + 1, bool(terminated) or bool(truncated)
        out.append(ret)
    return float(np.mean(np.array(out, dtype=np.float32)))


@pytest.fixture(scope="module")
def cartpole():
    return gymnax.make("CartPole-v1")


@pytest.fixture(scope="module")
def catch():
    return gymnax.make("Catch-bsuite")


# --------------------------------------------------------------------------------------------
# Learning CartPole (random policy: about 22)
# --------------------------------------------------------------------------------------------

# SB3 zoo's CartPole DQN (train_freq 256, 128 gradient steps, target every 10 steps) with a third
# of its budget and a 64 x 64 network. Seeds 0-7 reached greedy returns of 95 to 340 over 10
# episodes (random: 23); every seed here must pass 60.
DQN_CARTPOLE = dqn.DQNConfig(
    steps=16384,
    learning_rate=2.3e-3,
    batch_size=64,
    buffer_size=16384,
    learning_starts=1000,
    gamma=0.99,
    target_update_interval=10,
    train_freq=256,
    gradient_steps=128,
    exploration_fraction=0.16,
    exploration_final_eps=0.04,
    net_width=64,
    net_depth=2,
    curve_points=8,
)

# PPO with 4 envs, VecNormalize and linear schedules of the learning rate and clip range. Seeds
# 0-7 reached greedy returns of 457 to 500 over 10 episodes; every seed here must pass 200.
PPO_CARTPOLE = ppo.PPOConfig(
    steps=16384,
    n_envs=4,
    n_steps=64,
    batch_size=64,
    n_epochs=10,
    gamma=0.99,
    learning_rate=1e-3,
    learning_rate_schedule="linear",
    clip_range_schedule="linear",
    normalize=True,
    net_width=64,
    net_depth=1,
    curve_points=8,
)


def test_dqn_learns_cartpole(cartpole):
    env, params = cartpole
    seeds = np.arange(4)
    out = dqn.make_train(DQN_CARTPOLE, env, params, None, compiler_options=FAST)(seeding.seed_keys(seeds))
    eval_keys = seeding.seed_keys(seeds + 1000)
    scores = np.asarray(evaluate.evaluate(DQN_CARTPOLE, env, params, out, eval_keys, episodes=10))
    assert (scores > 60).all(), scores
    assert (np.asarray(out.n_updates) == DQN_CARTPOLE.n_updates).all()
    assert np.asarray(out.learned_by_action).sum(axis=1).tolist() == [DQN_CARTPOLE.learned_transitions()] * 4
    # The run's mean training return is the episodes' mean over every stretch.
    np.testing.assert_array_less(np.asarray(out.mean_episode_return), np.nanmax(np.asarray(out.episode_returns), 1))
    # evaluate() is the greedy policy's episodes (seed 0, fewer episodes: a Python loop is slow).
    one = take(out.params, 0)
    greedy = jax.jit(lambda obs: dqn.greedy_actions(DQN_CARTPOLE, one, obs[None], (4,))[0])
    by_loop = greedy_loop(env, params, greedy, eval_keys[0], 2)
    two = evaluate.evaluate(DQN_CARTPOLE, env, params, jax.tree.map(lambda x: x[:1], out), eval_keys[:1], episodes=2)
    assert float(two[0]) == pytest.approx(by_loop, rel=1e-6)


def test_ppo_learns_cartpole_with_vec_envs_normalisation_and_schedules(cartpole):
    env, params = cartpole
    seeds = np.arange(4)
    out = ppo.make_train(PPO_CARTPOLE, env, params, None, compiler_options=FAST)(seeding.seed_keys(seeds))
    eval_keys = seeding.seed_keys(seeds + 1000)
    scores = np.asarray(evaluate.evaluate(PPO_CARTPOLE, env, params, out, eval_keys, episodes=10))
    assert (scores > 200).all(), scores
    stats = out.obs_stats
    # VecNormalize's count: the reset observations and every step's, of all envs.
    np.testing.assert_allclose(np.asarray(stats.count), ppo.NORM_COUNT0 + 4 + 16384, rtol=1e-6)
    assert (np.asarray(stats.var) > 0).all() and not np.allclose(np.asarray(stats.var), 1.0)
    # evaluate() uses the normaliser frozen at the run's end.
    one, one_stats = take(out.params, 0), take(stats, 0)
    greedy = jax.jit(lambda obs: ppo.greedy_actions(PPO_CARTPOLE, one, obs[None], (4,), obs_stats=one_stats)[0])
    by_loop = greedy_loop(env, params, greedy, eval_keys[0], 2)
    two = evaluate.evaluate(PPO_CARTPOLE, env, params, jax.tree.map(lambda x: x[:1], out), eval_keys[:1], episodes=2)
    assert float(two[0]) == pytest.approx(by_loop, rel=1e-6)


def test_linear_schedule_is_sb3s_progress_remaining():
    cfg = ppo.PPOConfig(steps=1024, n_envs=4, n_steps=64, batch_size=64)
    # 4 rollouts of 256: SB3 trains after 256, 512, 768 and 1024 steps.
    np.testing.assert_allclose([float(cfg.progress_remaining(u)) for u in range(4)], [0.75, 0.5, 0.25, 0.0])


# --------------------------------------------------------------------------------------------
# A seed alone equals the same seed among four (Catch: rewards of -1, 0 and 1, so ASRN noises)
# --------------------------------------------------------------------------------------------

DQN_CATCH = dqn.DQNConfig(
    steps=800,
    learning_starts=0,  # SB3 zoo's Acrobot setting
    gradient_steps=-1,  # as many as train_freq, as SB3's -1
    train_freq=4,
    buffer_size=800,
    batch_size=16,
    target_update_interval=100,
    net_width=16,
    net_depth=1,
    curve_points=4,
)
PPO_CATCH = ppo.PPOConfig(
    steps=512,
    n_envs=2,
    n_steps=32,
    batch_size=32,
    n_epochs=2,
    normalize=True,
    net_width=16,
    net_depth=1,
    curve_points=4,
)


@pytest.mark.parametrize("algo", ["dqn", "ppo"])
def test_a_seed_alone_equals_the_seed_among_four(algo, catch):
    """Exact for DQN. PPO's logs, counts, scheme and noise sums are exact too; its parameters equal
    to float32 rounding: XLA's CPU reductions and dots sum in another order for one run than for
    a batch (``jax.vmap(lambda g: g.sum(0))`` of a 64 x 16 block already differs in the last bit)."""
    env, params = catch
    module, cfg = (dqn, DQN_CATCH) if algo == "dqn" else (ppo, PPO_CATCH)
    k = 2000 if algo == "dqn" else 100  # the fit falls after Catch's first rewards of -1 and 1
    train = module.make_train(cfg, env, params, scheme.SchemeParams(calibration=k), compiler_options=FAST)
    together = jax.device_get(train(seeding.seed_keys([5, 1, 2, 5]), conditions("asrn", "asrn", "none", "none")))
    alone = jax.device_get(train(seeding.seed_keys([5]), conditions("asrn")))
    one, solo = take(together, 0), take(alone, 0)
    for a, b in zip(leaves(one._replace(params=None)), leaves(solo._replace(params=None)), strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(leaves(one.params), leaves(solo.params), strict=True):
        if algo == "dqn":
            np.testing.assert_array_equal(a, b)
        else:
            np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    learned = np.asarray(together.learned_by_action)
    assert learned.shape == (4, 3) and (learned.sum(axis=1) == cfg.learned_transitions()).all()
    noise_sq = np.asarray(together.noise_sq_by_action)
    assert (noise_sq[:2].sum(axis=1) > 0).all()  # asrn put noise on the rewards
    np.testing.assert_array_equal(noise_sq[2:], 0.0)  # none did not
    # The squared noise logged is the noise the scheme drew: its variance sum, to sampling error.
    drawn = float(np.asarray(together.scheme.noise_sq_sum)[0])
    assert noise_sq[0].sum() == pytest.approx(drawn, rel=0.25)
    assert np.asarray(together.episode_counts).sum() > 0


def test_dqn_zoo_acrobot_accounting():
    """learning_starts=0 and gradient_steps=-1: a gradient step per env step from the first block."""
    assert DQN_CATCH.n_gradient_steps == 4
    assert DQN_CATCH.n_updates == DQN_CATCH.steps == 800
    assert DQN_CATCH.learned_transitions() == 800 * 16
    with pytest.raises(ValueError, match="gradient_steps must be >= 1, or -1"):
        dqn.DQNConfig(gradient_steps=0)


def test_dqn_gradient_steps_are_one_scan(cartpole):
    """The program does not grow with the gradient steps per block (a Python loop of 128 did:
    over 4.5 minutes of compile at SB3 zoo's CartPole settings)."""
    env, params = cartpole
    keys, noise = seeding.seed_keys([0]), conditions("none")

    def program_size(g: int) -> int:
        cfg = dqn.DQNConfig(**{**DQN_CATCH.to_dict(), "gradient_steps": g, "train_freq": 256, "steps": 1024})
        train = dqn.make_train(cfg, env, params, None)
        return len(str(jax.make_jaxpr(train.jitted)(keys, noise)))

    two, many = program_size(2), program_size(128)
    assert many < 1.01 * two, (two, many)  # the numbers in it differ (2 or 128); a loop would be ~60x


# --------------------------------------------------------------------------------------------
# The convolution torso on MinAtar
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def breakout():
    return gymnax.make("Breakout-MinAtar")


def test_conv_torso_on_minatar(breakout):
    env, params = breakout
    shape = env.observation_space(params).shape
    assert shape == (10, 10, 4)
    cfg = dqn.DQNConfig(steps=64, learning_starts=32, buffer_size=64, batch_size=8, curve_points=2)
    out = dqn.make_train(cfg, env, params, None, compiler_options=FAST)(seeding.seed_keys([0]))
    net = take(out.params, 0)["params"]
    # The MinAtar paper's network: a 3x3 convolution of 16 channels (no padding: 8x8), 128 units.
    assert net["Conv_0"]["kernel"].shape == (3, 3, 4, 16)
    assert net["Dense_0" if "Dense_0" in net else "TorchDense_0"]["kernel"].shape == (8 * 8 * 16, 128)
    obs = jnp.zeros((5, *shape))
    assert dqn.greedy_actions(cfg, take(out.params, 0), obs, shape).shape == (5,)
    with pytest.raises(ValueError, match="needs obs_shape"):
        dqn.greedy_actions(cfg, take(out.params, 0), obs.reshape(5, -1))
    score = evaluate.evaluate(cfg, env, params, out, seeding.seed_keys([9]), episodes=1, max_steps=20)
    assert np.isfinite(np.asarray(score)).all()

    pcfg = ppo.PPOConfig(steps=64, n_envs=2, n_steps=16, batch_size=16, n_epochs=1, curve_points=2)
    pout = ppo.make_train(pcfg, env, params, None, compiler_options=FAST)(seeding.seed_keys([0]))
    pnet = take(pout.params, 0)["params"]
    assert pnet["Conv_0"]["kernel"].shape == (3, 3, 4, 16) and pnet["pi"]["kernel"].shape == (128, 3)
    assert ppo.greedy_actions(pcfg, take(pout.params, 0), obs, shape).shape == (5,)


def test_torso_choice(breakout, cartpole):
    env, params = breakout
    mlp = dqn.q_network(dqn.DQNConfig(torso="mlp", net_arch=(32,)), 3, (10, 10, 4))
    p = mlp.init(jax.random.key(0), jnp.zeros((400,)))["params"]
    assert p["TorchDense_0"]["kernel"].shape == (400, 32) and "Conv_0" not in p
    assert dqn.q_network(dqn.DQNConfig(), 3, (10, 10, 4)).torso == "conv"
    assert dqn.q_network(dqn.DQNConfig(), 2, (4,)).torso == "mlp"
    assert ppo.actor_critic(ppo.PPOConfig(), 3, (10, 5)).torso == "mlp"  # Catch's 10 x 5 board: flattened
    env, params = cartpole
    with pytest.raises(ValueError, match="torso='conv' needs an image"):
        dqn.make_train(dqn.DQNConfig(torso="conv"), env, params)


# --------------------------------------------------------------------------------------------
# Refusals
# --------------------------------------------------------------------------------------------


def test_a_gymnasium_env_is_refused(cartpole):
    gymnasium = pytest.importorskip("gymnasium")
    genv = gymnasium.make("CartPole-v1")
    for module, cfg in ((dqn, dqn.DQNConfig()), (ppo, ppo.PPOConfig())):
        with pytest.raises(TypeError, match=r"gymnax environment.*gymnax\.make"):
            module.make_train(cfg, genv, cartpole[1])


def test_a_continuous_action_space_is_refused():
    env, params = gymnax.make("Pendulum-v1")
    for module, cfg in ((dqn, dqn.DQNConfig()), (ppo, ppo.PPOConfig())):
        with pytest.raises(ValueError, match="discrete action space"):
            module.make_train(cfg, env, params)


def test_integer_seeds_for_keys_and_missing_noise_are_refused(catch):
    env, params = catch
    train = dqn.make_train(DQN_CATCH, env, params, scheme.SchemeParams(calibration=100))
    with pytest.raises(TypeError, match=r"typed jax\.random keys.*seed_keys"):
        train(np.array([0, 1]), conditions("asrn", "asrn"))
    with pytest.raises(ValueError, match="noise must be a NoiseParams"):
        train(seeding.seed_keys([0]))


@pytest.mark.parametrize(
    "cls, kwargs, match",
    [
        (dqn.DQNConfig, {"torso": "cnn"}, "torso must be one of"),
        (dqn.DQNConfig, {"net_arch": (64, 0)}, "net_arch"),
        (ppo.PPOConfig, {"n_envs": 0}, "n_envs"),
        (ppo.PPOConfig, {"n_envs": 3, "n_steps": 64, "batch_size": 128, "steps": 768}, "batch_size must divide n_envs"),
        (ppo.PPOConfig, {"n_envs": 4, "steps": 1024 + 256}, "multiple of n_envs"),
        (ppo.PPOConfig, {"learning_rate_schedule": "cosine"}, "learning_rate_schedule must be one of"),
        (ppo.PPOConfig, {"normalize": 1}, "normalize must be a bool"),
        (ppo.PPOConfig, {"activation": "gelu"}, "activation must be one of"),
    ],
)
def test_bad_config_refused(cls, kwargs, match):
    with pytest.raises(ValueError, match=match):
        cls(**kwargs)


def test_memory_estimate_is_the_buffer_for_dqn():
    cfg = dqn.DQNConfig(buffer_size=100_000, net_width=256)
    per_run = 100_000 * (2 * 4 + 3) * 4
    one = dqn.estimate_bytes(cfg, (4,), 2, 1)
    assert per_run < one < 1.5 * per_run
    assert dqn.estimate_bytes(cfg, (4,), 2, 64) == 64 * one
    assert ppo.estimate_bytes(ppo.PPOConfig(n_envs=8, n_steps=32, batch_size=256, steps=256), (4,), 2, 2) > 0
