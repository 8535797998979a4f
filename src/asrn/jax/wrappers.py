"""Reward wrappers for gymnax-interface environments, with bsuite's definitions.

bsuite's ``noise`` and ``scale`` experiments (Osband et al. 2020) wrap a task so that every reward
after the first observation is perturbed: ``RewardNoise`` adds ``noise_scale * Normal(0, 1)``,
``RewardScale`` multiplies by ``reward_scale`` (``bsuite.utils.wrappers``). The classes here do
the same to a gymnax environment, as pure functions of the step's key: the noise is drawn from a
key folded out of the key ``step`` receives, so the wrapped environment's own draws (its
transitions, its resets) are those of the unwrapped one, step for step.

Everything else (``reset``, the spaces, ``default_params``, any attribute) is the wrapped
environment's. The raw reward is kept in ``info["raw_reward"]``.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from asrn._validate import check_real

_NOISE_STREAM = 0x4E015E
"""Folded into a step's key for the wrapper's draw (any constant other than the env's own use)."""


class _RewardWrapper:
    """Delegates everything to ``env`` except the reward of ``step``."""

    def __init__(self, env: Any):
        if not (callable(getattr(env, "step", None)) and callable(getattr(env, "reset", None))):
            raise TypeError(f"env must be a gymnax-interface environment (step, reset), got {type(env).__name__}")
        self._env = env

    @property
    def unwrapped(self) -> Any:
        env = self._env
        return env.unwrapped if isinstance(env, _RewardWrapper) else env

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        return getattr(self._env, name)

    def reset(self, key: jax.Array, params: Any = None) -> Any:
        return self._env.reset(key, params)

    def _reward(self, key: jax.Array, reward: jax.Array) -> jax.Array:  # pragma: no cover - abstract
        raise NotImplementedError

    def step(self, key: jax.Array, state: Any, action: Any, params: Any = None) -> tuple[Any, ...]:
        out = list(self._env.step(key, state, action, params))
        raw = jnp.asarray(out[2], jnp.float32)
        out[2] = self._reward(jax.random.fold_in(key, _NOISE_STREAM), raw)
        info = out[-1]
        if isinstance(info, dict):
            out[-1] = {**info, "raw_reward": raw}
        return tuple(out)


class RewardNoise(_RewardWrapper):
    """bsuite's ``RewardNoise``: ``r + noise_scale * Normal(0, 1)`` on every step's reward."""

    def __init__(self, env: Any, noise_scale: float):
        super().__init__(env)
        self.noise_scale = check_real("noise_scale", noise_scale, low=0.0)

    def _reward(self, key: jax.Array, reward: jax.Array) -> jax.Array:
        return reward + self.noise_scale * jax.random.normal(key, jnp.shape(reward), jnp.float32)

    @property
    def name(self) -> str:
        return f"{getattr(self._env, 'name', type(self._env).__name__)}+noise{self.noise_scale:g}"


class RewardScale(_RewardWrapper):
    """bsuite's ``RewardScale``: ``reward_scale * r`` on every step's reward."""

    def __init__(self, env: Any, reward_scale: float):
        super().__init__(env)
        self.reward_scale = check_real("reward_scale", reward_scale, low=0.0, low_open=True)

    def _reward(self, key: jax.Array, reward: jax.Array) -> jax.Array:
        return reward * jnp.float32(self.reward_scale)

    @property
    def name(self) -> str:
        return f"{getattr(self._env, 'name', type(self._env).__name__)}+scale{self.reward_scale:g}"


class EndIsTerminal(_RewardWrapper):
    """Every end of an episode is a termination (nothing to bootstrap from), a time limit included:
    for a port whose episodes end by its time limit where the original terminates (gymnax's
    DiscountingChain against bsuite's)."""

    def _reward(self, key: jax.Array, reward: jax.Array) -> jax.Array:
        return reward

    def step(self, key: jax.Array, state: Any, action: Any, params: Any = None) -> tuple[Any, ...]:
        out = list(super().step(key, state, action, params))
        if len(out) == 6:  # (obs, state, reward, terminated, truncated, info)
            out[3] = jnp.logical_or(out[3], out[4])
            out[4] = jnp.zeros_like(out[4])
        elif isinstance(out[-1], dict) and "discount" in out[-1]:  # (obs, state, reward, done, info)
            out[-1] = {**out[-1], "discount": jnp.where(out[3], 0.0, out[-1]["discount"])}
        return tuple(out)


__all__ = ["EndIsTerminal", "RewardNoise", "RewardScale"]
