"""The JAX deep bandit against the Gymnasium one on fixed action sequences (rewards by choice,
episode length, truncation, spaces), vmap over seeds, determinism, gymnax compatibility, and
refused settings."""

from __future__ import annotations

import math
from functools import partial

import numpy as np
import pytest

jax = pytest.importorskip("jax")
gymnax = pytest.importorskip("gymnax")
import jax.numpy as jnp  # noqa: E402

from asrn.envs.deep_bandit import BORING, INTERESTING, DeepBanditEnv  # noqa: E402
from asrn.jax import envs as je  # noqa: E402
from asrn.jax.seeding import seed_keys, split_streams  # noqa: E402

KW = dict(n_features=5, mu_boring=-0.5, sigma_boring=0.3, mu_interesting=1.0, sigma_interesting=4.0, episode_length=7)
STEPS = 4000
ACTIONS = np.random.default_rng(0).integers(0, 2, STEPS)  # one fixed action sequence for both envs


@partial(jax.jit, static_argnums=0)
def _rollout(env, params, key, actions):
    """Any gymnax env driven by a fixed action sequence, the way an agent drives it."""
    k_reset, k_steps = jax.random.split(key)
    obs, state = env.reset(k_reset, params)

    def body(carry, x):
        obs, state = carry
        t, action = x
        step_key = jax.random.fold_in(k_steps, t)
        obs2, state2, reward, terminated, truncated, info = env.step(step_key, state, action, params)
        out = dict(obs=obs, reward=reward, terminated=terminated, truncated=truncated, final=info["final_observation"])
        return (obs2, state2), out

    _, out = jax.lax.scan(body, (obs, state), (jnp.arange(actions.shape[0]), actions))
    return out


def _gym_rollout(actions: np.ndarray, seed: int, **kw) -> dict[str, np.ndarray]:
    env = DeepBanditEnv(**kw)
    obs, _ = env.reset(seed=seed)
    rows = []
    for a in actions:
        obs2, reward, terminated, truncated, info = env.step(int(a))
        assert info["interesting"] == (a == INTERESTING)
        rows.append((obs, reward, terminated, truncated))
        obs = env.reset()[0] if terminated or truncated else obs2
    obs, reward, terminated, truncated = (np.array(x) for x in zip(*rows, strict=True))
    return dict(obs=obs, reward=reward, terminated=terminated, truncated=truncated)


def _jax_rollout(actions: np.ndarray, key, **kw) -> dict[str, np.ndarray]:
    env = je.DeepBandit(**KW)  # equal envs: one compile; the params (n_features kept) are traced
    params = je.make_params(**kw)
    return jax.tree.map(np.asarray, _rollout(env, params, key, jnp.asarray(actions, jnp.int32)))


@pytest.fixture(scope="module")
def both() -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    return _gym_rollout(ACTIONS, seed=0, **KW), _jax_rollout(ACTIONS, seed_keys(0), **KW)


def test_episode_end_equals_the_gymnasium_envs(both):
    gym_out, jax_out = both
    assert not gym_out["terminated"].any() and not jax_out["terminated"].any()
    np.testing.assert_array_equal(jax_out["truncated"], gym_out["truncated"])
    np.testing.assert_array_equal(np.flatnonzero(jax_out["truncated"]) % 7, 6)  # every 7th step
    # Auto-reset: the step after a truncation shows the new episode's first observation, and the
    # finished episode's last one is in info["final_observation"].
    done = jax_out["truncated"][:-1]
    assert not np.array_equal(jax_out["final"][:-1][done], jax_out["obs"][1:][done])
    np.testing.assert_array_equal(jax_out["final"][:-1][~done], jax_out["obs"][1:][~done])


@pytest.mark.parametrize("choice", [BORING, INTERESTING])
def test_rewards_by_choice_have_the_gymnasium_envs_distribution(both, choice):
    """Mean and variance of each choice's rewards near the arm's (a 4.5-sigma band that a wrong
    mean or scale fails), and the same distribution in both envs (Kolmogorov-Smirnov)."""
    stats = pytest.importorskip("scipy.stats")
    gym_out, jax_out = both
    mine = ACTIONS == choice
    arm = "boring" if choice == BORING else "interesting"
    mu, sigma = KW[f"mu_{arm}"], KW[f"sigma_{arm}"]
    for out in (gym_out, jax_out):
        x = out["reward"][mine].astype(np.float64)
        assert abs(x.mean() - mu) < 4.5 * sigma / math.sqrt(x.size)
        assert abs(x.var() / sigma**2 - 1.0) < 4.5 * math.sqrt(2.0 / x.size)
    assert jax_out["reward"].dtype == np.float32
    assert stats.ks_2samp(gym_out["reward"][mine], jax_out["reward"][mine]).pvalue > 1e-3


def test_observations_and_spaces_equal_the_gymnasium_envs(both):
    gym_out, jax_out = both
    env, gym_env = je.DeepBandit(**KW), DeepBanditEnv(**KW)
    space, gym_space = env.observation_space(env.default_params), gym_env.observation_space
    assert tuple(space.shape) == gym_space.shape == (5,) and np.dtype(space.dtype) == gym_space.dtype == np.float32
    assert float(space.low) == gym_space.low.min() == gym_space.low.max() == -1.0
    assert float(space.high) == gym_space.high.min() == gym_space.high.max() == 1.0
    assert env.action_space(env.default_params).n == gym_env.action_space.n == env.num_actions == 2
    obs = jax_out["obs"]
    assert obs.shape == (STEPS, 5) and obs.dtype == np.float32 and bool(np.all(space.contains(obs)))
    for x in (gym_out["obs"], obs):  # uniform on [-1, 1]: mean 0, variance 1/3
        assert abs(x.mean()) < 4.5 * math.sqrt(1 / 3 / x.size)
        assert abs(x.var() - 1 / 3) < 0.01


def test_the_deterministic_boring_choice_pays_exactly_mu_boring():
    kw = dict(KW, sigma_boring=0.0, mu_boring=0.25)  # same n_features: the compiled rollout serves
    jax_out = _jax_rollout(ACTIONS, seed_keys(1), **kw)
    gym_out = _gym_rollout(ACTIONS[:200], seed=1, **kw)
    assert (jax_out["reward"][ACTIONS == BORING] == np.float32(0.25)).all()
    assert (gym_out["reward"][ACTIONS[:200] == BORING] == 0.25).all()


def test_an_invalid_action_gets_a_nan_reward():
    actions = ACTIONS.copy()
    actions[[3, 10]] = [2, -1]
    out = _jax_rollout(actions, seed_keys(0), **KW)
    assert np.isnan(out["reward"][[3, 10]]).all() and not np.isnan(np.delete(out["reward"], [3, 10])).any()


def test_vmapped_seeds_equal_each_alone_and_same_seed_same_numbers():
    env = je.DeepBandit(**KW)
    keys = split_streams(seed_keys([0, 5, 9])).env
    actions = jnp.asarray(ACTIONS, jnp.int32)
    many = jax.jit(jax.vmap(_rollout.__wrapped__, in_axes=(None, None, 0, None)), static_argnums=0)(
        env, env.default_params, keys, actions
    )
    many = jax.tree.map(np.asarray, many)
    for i, key in enumerate(keys):
        alone = jax.tree.map(np.asarray, _rollout(env, env.default_params, key, actions))
        for name in alone:  # outcomes identical, numbers to float32 rounding (fusions may differ)
            if alone[name].dtype == bool:
                np.testing.assert_array_equal(many[name][i], alone[name])
            else:
                np.testing.assert_allclose(many[name][i], alone[name], rtol=1e-6, atol=1e-6)
        if i == 0:
            first = alone
    again = jax.tree.map(np.asarray, _rollout(env, env.default_params, keys[0], actions))
    for name in again:
        np.testing.assert_array_equal(again[name], first[name])
    assert not np.array_equal(many["reward"][0], many["reward"][1])


def test_an_agent_written_for_gymnax_runs_on_cartpole_and_the_bandit_unchanged():
    cartpole, cp_params = gymnax.make("CartPole-v1")
    out = _rollout(cartpole, cp_params, jax.random.key(0), jnp.zeros(50, jnp.int32))
    assert out["obs"].shape == (50, 4) and out["terminated"].any()  # always left: the pole falls
    bandit = je.DeepBandit(**KW)
    assert bandit.default_params.max_steps_in_episode == 7  # gymnax's name for episode_length


def test_equal_envs_are_interchangeable():
    assert je.DeepBandit(**KW) == je.DeepBandit(**KW) and hash(je.DeepBandit(**KW)) == hash(je.DeepBandit(**KW))
    assert je.DeepBandit(**KW) != je.DeepBandit(**dict(KW, sigma_interesting=1.0))


def test_sample_obs():
    params = je.make_params(n_features=3)
    x = np.asarray(je.sample_obs(jax.random.key(0), params, 1000))
    assert x.shape == (1000, 3) and x.dtype == np.float32 and (x >= -1).all() and (x < 1).all()
    assert je.sample_obs(jax.random.key(0), params, None).shape == (3,)


@pytest.mark.parametrize(
    "bad",
    [
        dict(n_features=0),
        dict(n_features=2.5),
        dict(episode_length=0),
        dict(sigma_boring=-1.0),
        dict(sigma_interesting=math.inf),
        dict(mu_boring=math.nan),
        dict(mu_interesting="1"),
    ],
)
def test_bad_settings_are_refused_as_the_gymnasium_env_refuses_them(bad):
    with pytest.raises(ValueError) as gym_err:
        DeepBanditEnv(**bad)
    with pytest.raises(ValueError) as jax_err:
        je.DeepBandit(**bad)
    assert str(jax_err.value) == str(gym_err.value)
