"""What the JAX agents share: their networks (Flax), the environment step, the logs of a run, and
the checks of a call.

The networks are initialised as Stable-Baselines3 initialises its own, so that the two engines
start from the same distribution of weights: DQN's Q-network as torch's ``nn.Linear`` (weights and
biases uniform in ``+-1/sqrt(fan_in)``), PPO's actor-critic with SB3's orthogonal init (gain
``sqrt(2)`` for the hidden layers, 0.01 for the policy head, 1 for the value head, zero biases).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp


def _torch_bias_init(fan_in: int) -> Callable[..., jax.Array]:
    bound = 1.0 / math.sqrt(fan_in)

    def init(key: jax.Array, shape: Sequence[int], dtype: Any = jnp.float32) -> jax.Array:
        return jax.random.uniform(key, shape, dtype, -bound, bound)

    return init


class TorchDense(nn.Module):
    """A dense layer initialised as torch's ``nn.Linear`` (uniform in ``+-1/sqrt(fan_in)``)."""

    features: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        fan_in = x.shape[-1]
        kernel = self.param(
            "kernel", nn.initializers.variance_scaling(1 / 3, "fan_in", "uniform"), (fan_in, self.features)
        )
        bias = self.param("bias", _torch_bias_init(fan_in), (self.features,))
        return x @ kernel + bias


class QNetwork(nn.Module):
    """SB3's DQN ``QNetwork``: a ReLU MLP from the flat observation to one value per action."""

    hidden: tuple[int, ...]
    n_actions: int

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        x = obs
        for width in self.hidden:
            x = nn.relu(TorchDense(width)(x))
        return TorchDense(self.n_actions)(x)


class ActorCritic(nn.Module):
    """SB3's ``ActorCriticPolicy`` for a discrete action: separate tanh MLPs for the policy and the
    value, orthogonal init. Returns ``(logits, value)``."""

    hidden: tuple[int, ...]
    n_actions: int

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        ortho = nn.initializers.orthogonal
        zeros = nn.initializers.zeros
        pi, vf = obs, obs
        for width in self.hidden:
            pi = nn.tanh(nn.Dense(width, kernel_init=ortho(math.sqrt(2)), bias_init=zeros)(pi))
        for width in self.hidden:
            vf = nn.tanh(nn.Dense(width, kernel_init=ortho(math.sqrt(2)), bias_init=zeros)(vf))
        logits = nn.Dense(self.n_actions, kernel_init=ortho(0.01), bias_init=zeros)(pi)
        value = nn.Dense(1, kernel_init=ortho(1.0), bias_init=zeros)(vf)
        return logits, value[..., 0]


class EnvStep(NamedTuple):
    """One environment step, whatever the gymnax version's return convention."""

    obs: jax.Array
    """The next observation (flat float32; already the reset one when the episode ended)."""
    state: Any
    reward: jax.Array
    terminated: jax.Array
    """A natural end: nothing to bootstrap from."""
    truncated: jax.Array
    """A time limit: bootstrap from ``final_obs``."""
    final_obs: jax.Array
    """The episode's true last observation (``obs`` when it did not end)."""


def flat_obs(obs: Any) -> jax.Array:
    return jnp.ravel(jnp.asarray(obs, dtype=jnp.float32))


def env_step(env: Any, key: jax.Array, state: Any, action: jax.Array, params: Any) -> EnvStep:
    """``env.step`` read into an :class:`EnvStep`.

    gymnax >= 1.1 returns ``(obs, state, reward, terminated, truncated, info)`` with the last
    observation in ``info["final_observation"]``; earlier versions (and envs written to their
    interface) return ``(obs, state, reward, done, info)``, where ``info["discount"] == 0`` marks a
    termination (a done with discount 1 is a truncation) and ``info["final_observation"]``, when
    present, the last observation.
    """
    out = env.step(key, state, action, params)
    if len(out) == 6:
        obs, state, reward, terminated, truncated, info = out
    elif len(out) == 5:
        obs, state, reward, done, info = out
        done = jnp.asarray(done, dtype=bool)
        if isinstance(info, dict) and "discount" in info:
            terminated = done & (jnp.asarray(info["discount"]) == 0)
        elif isinstance(info, dict) and "truncated" in info:
            terminated = done & ~jnp.asarray(info["truncated"], dtype=bool)
        else:
            terminated = done
        truncated = done & ~terminated
    else:
        raise ValueError(f"env.step must return 5 or 6 values (gymnax's interface), got {len(out)}")
    final = info.get("final_observation", obs) if isinstance(info, dict) else obs
    return EnvStep(
        obs=flat_obs(obs),
        state=state,
        reward=jnp.asarray(reward, dtype=jnp.float32).reshape(()),
        terminated=jnp.asarray(terminated, dtype=bool).reshape(()),
        truncated=jnp.asarray(truncated, dtype=bool).reshape(()) & ~jnp.asarray(terminated, dtype=bool).reshape(()),
        final_obs=flat_obs(final),
    )


def n_actions(env: Any, env_params: Any) -> int:
    """The number of discrete actions of ``env`` (refused for any other action space)."""
    space = env.action_space(env_params)
    n = getattr(space, "n", None)
    if n is None or getattr(space, "shape", ()) not in ((), None):
        raise ValueError(f"the JAX agents need a discrete action space, got {type(space).__name__}")
    return int(n)


def obs_size(env: Any, env_params: Any) -> int:
    shape = env.observation_space(env_params).shape
    return int(math.prod(shape))


def is_deep_bandit(env: Any) -> bool:
    """Whether ``env`` is the JAX deep bandit (its actions are the boring and interesting choices)."""
    try:
        from asrn.jax.envs import DeepBandit
    except ImportError:  # pragma: no cover - the envs module is part of the same package
        return False
    return isinstance(env, DeepBandit)


class Logs(NamedTuple):
    """Per-stretch sums of one seed's run (``points`` stretches of equal env steps)."""

    td_sum: jax.Array
    """f32[2, points]: sum of the TD losses of learned transitions with action 0 / action 1."""
    td_count: jax.Array
    """i32[2, points]: how many."""
    return_sum: jax.Array
    """f32[points]: sum of the returns of the episodes that ended in the stretch."""
    return_count: jax.Array
    """i32[points]."""
    episode_return: jax.Array
    """f32: the return of the episode under way."""


def init_logs(points: int) -> Logs:
    return Logs(
        td_sum=jnp.zeros((2, points), jnp.float32),
        td_count=jnp.zeros((2, points), jnp.int32),
        return_sum=jnp.zeros((points,), jnp.float32),
        return_count=jnp.zeros((points,), jnp.int32),
        episode_return=jnp.zeros((), jnp.float32),
    )


def stretch(t: jax.Array | int, steps: int, points: int) -> jax.Array:
    """The log stretch of env step ``t`` (0-based) of a run of ``steps``."""
    return jnp.minimum(jnp.asarray(t, jnp.int32) * points // steps, points - 1)


def log_episode(logs: Logs, k: jax.Array, reward: jax.Array, done: jax.Array) -> Logs:
    ret = logs.episode_return + reward
    return logs._replace(
        return_sum=logs.return_sum.at[k].add(jnp.where(done, ret, 0.0)),
        return_count=logs.return_count.at[k].add(done.astype(jnp.int32)),
        episode_return=jnp.where(done, 0.0, ret),
    )


def log_td(logs: Logs, k: jax.Array, td: jax.Array, actions: jax.Array, mask: jax.Array | None = None) -> Logs:
    """Add the TD losses ``td`` of a batch (action 0 / action 1 apart) to stretch ``k``."""
    one = actions == 1
    w = jnp.ones_like(td) if mask is None else mask.astype(jnp.float32)
    sums = jnp.stack([jnp.sum(td * w * ~one), jnp.sum(td * w * one)])
    counts = jnp.stack([jnp.sum(w * ~one), jnp.sum(w * one)]).astype(jnp.int32)
    return logs._replace(td_sum=logs.td_sum.at[:, k].add(sums), td_count=logs.td_count.at[:, k].add(counts))


def mean_or_nan(total: jax.Array, count: jax.Array) -> jax.Array:
    return jnp.where(count > 0, total / jnp.maximum(count, 1), jnp.nan).astype(jnp.float32)


def check_noise(noise: Any, n: int) -> None:
    """Refuse NoiseParams whose leaves are not one float per seed."""
    for name, leaf in zip(getattr(noise, "_fields", ()), noise, strict=False):
        shape = jnp.shape(leaf)
        if shape != (n,):
            raise ValueError(f"noise.{name} must have one value per seed, shape ({n},), got {shape}")
