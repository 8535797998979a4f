"""The return of a trained JAX agent's final policy, and of a uniformly random one, on any
gymnax-interface environment: full episodes, every seed at once, under one ``jit``.

- :func:`evaluate` (and :func:`make_evaluate`, to compile once and call many times): the mean
  return over ``episodes`` episodes of each seed's final *deterministic* policy, as SB3 zoo
  evaluates with ``deterministic=True``: DQN's greedy action (argmax of Q), PPO's argmax of the
  policy's logits; a PPO trained with ``normalize=True`` sees its observations normalised by the
  statistics of the run's end, frozen (VecNormalize with ``training=False``).
- :func:`evaluate_policy`: the same loop for any policy ``act(policy, obs, key) -> action``; it
  returns every episode's return.
- :func:`random_return`: the mean return of the uniformly random policy (``R_random`` of a
  normalised score).

How an episode runs (the random streams, so that a plain loop can reproduce it): episode ``e`` of a
seed with key ``k`` uses ``k_e = fold_in(k, e)`` split into ``(k_reset, k_env, k_act)``; it starts
from ``env.reset(k_reset, params)`` and its step ``t`` (from 0) draws the action with
``fold_in(k_act, t)`` and steps the env with ``fold_in(k_env, t)``. It ends at the first step with
``terminated`` or ``truncated`` (gymnax ends every episode by ``max_steps_in_episode``), or at the
step guard ``max_steps`` (static: default the env's ``max_steps_in_episode``); an episode cut by
the guard counts the return it had. The episodes of all seeds run side by side in one
``lax.while_loop`` that stops when every one has ended.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from asrn._validate import check_int
from asrn.jax import _nets

_CACHE: dict[tuple[Any, ...], tuple[Any, Any, Callable[..., jax.Array]]] = {}
"""Compiled evaluations by (config, env, params, episodes, guard); the env and params are kept
alive beside their ``id``."""


def default_max_steps(env: Any, env_params: Any) -> int:
    """The env's episode length: ``max_steps_in_episode`` of its params (gymnax's truncation), or
    ``ValueError`` when it has none (then pass ``max_steps``)."""
    for owner in (env_params, env):
        value = getattr(owner, "max_steps_in_episode", None)
        if value is not None:
            return check_int("max_steps_in_episode", int(value), minimum=1)
    raise ValueError(f"{type(env).__name__} has no max_steps_in_episode: pass max_steps (the longest episode to run)")


def evaluate_policy(
    act: Callable[[Any, jax.Array, jax.Array], jax.Array],
    env: Any,
    env_params: Any,
    policy: Any,
    keys: jax.Array,
    *,
    episodes: int = 10,
    max_steps: int | None = None,
) -> jax.Array:
    """Every episode's return, f32[N, episodes], of the policy ``act`` for each of ``N`` seeds.

    ``act(policy_i, obs, key) -> action`` (traced: pure JAX) maps one seed's ``policy`` (a pytree
    whose leaves have the seed axis ``N``, or ``None``) and one observation (the env's shape) to an
    integer action; ``keys`` are typed ``jax.random`` keys, one per seed. Jitted on each call: for
    repeated calls wrap it in :func:`jax.jit` yourself, or use :func:`make_evaluate`.
    """
    _nets.check_env(env, env_params)
    n = _nets.check_keys(keys)
    episodes = check_int("episodes", episodes, minimum=1)
    guard = default_max_steps(env, env_params) if max_steps is None else check_int("max_steps", max_steps, minimum=1)
    if policy is not None:
        for leaf in jax.tree_util.tree_leaves(policy):
            if jnp.ndim(leaf) < 1 or jnp.shape(leaf)[0] != n:
                raise ValueError(f"policy's leaves must have the seed axis first ({n} seeds), got {jnp.shape(leaf)}")
    return jax.jit(_returns_fn(act, env, env_params, episodes, guard))(policy, keys)


def _returns_fn(act, env, env_params, episodes: int, guard: int) -> Callable[[Any, jax.Array], jax.Array]:
    """``(policy [N], keys [N]) -> f32[N, episodes]``, not jitted."""

    def episode(policy: Any, key: jax.Array) -> jax.Array:
        k_reset, k_env, k_act = jax.random.split(key, 3)
        obs, state = env.reset(k_reset, env_params)
        obs = jnp.asarray(obs, jnp.float32)

        def running(c):
            t, _, _, _, done = c
            return (t < guard) & ~done

        def step(c):
            t, obs, state, ret, _ = c
            action = jnp.asarray(act(policy, obs, jax.random.fold_in(k_act, t)), jnp.int32)
            st = _nets.env_step(env, jax.random.fold_in(k_env, t), state, action, env_params)
            return t + 1, st.obs.reshape(obs.shape), st.state, ret + st.reward, st.terminated | st.truncated

        init = (jnp.int32(0), obs, state, jnp.float32(0.0), jnp.bool_(False))
        return jax.lax.while_loop(running, step, init)[3]

    def one_seed(policy: Any, key: jax.Array) -> jax.Array:
        keys = jax.vmap(lambda e: jax.random.fold_in(key, e))(jnp.arange(episodes))
        return jax.vmap(episode, in_axes=(None, 0))(policy, keys)

    return jax.vmap(one_seed)


def _agent_act(cfg: Any, obs_shape: tuple[int, ...]) -> Callable[[Any, jax.Array, jax.Array], jax.Array]:
    """The deterministic policy of a DQN or PPO run: ``act((params, obs_stats), obs, key)``."""
    from asrn.jax import dqn, ppo

    if isinstance(cfg, dqn.DQNConfig):

        def act_dqn(policy: Any, obs: jax.Array, key: jax.Array) -> jax.Array:
            params, _ = policy
            return dqn.greedy_actions(cfg, params, obs[None], obs_shape)[0]

        return act_dqn
    if isinstance(cfg, ppo.PPOConfig):

        def act_ppo(policy: Any, obs: jax.Array, key: jax.Array) -> jax.Array:
            params, stats = policy
            return ppo.greedy_actions(cfg, params, obs[None], obs_shape, obs_stats=stats)[0]

        return act_ppo
    raise ValueError(f"cfg must be an asrn.jax.dqn.DQNConfig or asrn.jax.ppo.PPOConfig, got {type(cfg).__name__}")


def make_evaluate(
    cfg: Any, env: Any, env_params: Any, *, episodes: int = 10, max_steps: int | None = None
) -> Callable[[Any, jax.Array], jax.Array]:
    """The jitted ``evaluate(trained, keys [N]) -> f32[N]`` of :func:`evaluate` for these settings
    (one compile per number of seeds)."""
    _nets.check_env(env, env_params)
    act = _agent_act(cfg, _nets.obs_shape(env, env_params))
    episodes = check_int("episodes", episodes, minimum=1)
    guard = default_max_steps(env, env_params) if max_steps is None else check_int("max_steps", max_steps, minimum=1)
    key = (type(cfg), cfg, id(env), id(env_params), episodes, guard)
    if key not in _CACHE:
        if len(_CACHE) >= 16:
            _CACHE.pop(next(iter(_CACHE)))
        returns = _returns_fn(act, env, env_params, episodes, guard)
        _CACHE[key] = (env, env_params, jax.jit(lambda policy, keys: jnp.mean(returns(policy, keys), axis=-1)))
    compiled = _CACHE[key][2]

    def run(trained: Any, keys: jax.Array) -> jax.Array:
        params = getattr(trained, "params", None)
        if params is None:
            raise TypeError(
                f"trained must be the TrainOutput of asrn.jax.dqn or asrn.jax.ppo's train, got {type(trained).__name__}"
            )
        n = _nets.check_keys(keys)
        stats = getattr(trained, "obs_stats", None)
        if getattr(cfg, "normalize", False) and stats is None:
            raise ValueError("a PPO trained with normalize=True evaluates with its obs_stats: pass its TrainOutput")
        for leaf in jax.tree_util.tree_leaves((params, stats)):
            if jnp.ndim(leaf) < 1 or jnp.shape(leaf)[0] != n:
                raise ValueError(f"trained holds runs with another seed axis than keys ({n}): got {jnp.shape(leaf)}")
        return compiled((params, stats), keys)

    return run


def evaluate(
    cfg: Any,
    env: Any,
    env_params: Any,
    trained: Any,
    keys: jax.Array,
    *,
    episodes: int = 10,
    max_steps: int | None = None,
) -> jax.Array:
    """The mean return, f32[N], over ``episodes`` full episodes of each seed's final deterministic policy.

    ``cfg`` is the run's :class:`~asrn.jax.dqn.DQNConfig` or :class:`~asrn.jax.ppo.PPOConfig`,
    ``trained`` the ``TrainOutput`` its ``train`` returned for ``N`` seeds, ``keys`` ``N`` typed
    ``jax.random`` keys for the evaluation episodes (e.g. ``jax.random.fold_in`` of the training
    keys with a stream of your own; :func:`asrn.jax.seeding.seed_keys`). ``max_steps``: the static
    step guard (default the env's ``max_steps_in_episode``). Compiled once per settings and
    number of seeds (:func:`make_evaluate`).
    """
    return make_evaluate(cfg, env, env_params, episodes=episodes, max_steps=max_steps)(trained, keys)


def random_return(
    env: Any, env_params: Any, key: jax.Array, episodes: int = 100, *, max_steps: int | None = None
) -> float:
    """The mean return over ``episodes`` episodes of the uniformly random policy (each action with
    probability ``1/n``), from one typed ``jax.random`` key."""
    _nets.check_env(env, env_params)
    n_act = _nets.n_actions(env, env_params)
    dtype = getattr(key, "dtype", None)
    if dtype is None or not jax.dtypes.issubdtype(dtype, jax.dtypes.prng_key) or jnp.ndim(key) != 0:
        raise TypeError(
            f"key must be one typed jax.random key (jax.random.key(seed)), got "
            f"{type(key).__name__ if dtype is None else f'an array of {dtype} with shape {jnp.shape(key)}'}"
        )

    def uniform(policy: Any, obs: jax.Array, k: jax.Array) -> jax.Array:
        return jax.random.randint(k, (), 0, n_act)

    returns = evaluate_policy(uniform, env, env_params, None, key[None], episodes=episodes, max_steps=max_steps)
    return float(jnp.mean(returns))


__all__ = ["default_max_steps", "evaluate", "evaluate_policy", "make_evaluate", "random_return"]
