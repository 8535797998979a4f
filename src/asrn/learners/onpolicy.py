"""ASRN for on-policy actor-critics: drop-in subclasses of Stable-Baselines3's PPO and A2C.

Needs the ``deep`` extra (``pip install "asrn[deep]"``: torch and stable-baselines3).

What ASRN bins is how far a reward moves the critic's estimate: ``v_t = |delta_t|``, the one-step
TD error GAE uses for the transition, computed with the raw reward under the critic that scored
the rollout,

    delta_t = r_t + gamma (1 - done_t) V(s_{t+1}) - V(s_t),

and for a time-limit truncation ``r_t + gamma V(s_final) - V(s_t)``. ``v`` and the
noise are computed when the rollout is complete, just before SB3 computes the returns and
advantages; the noised rewards ``r'_t ~ Normal(r_t, N_b^2)`` then enter both in place of ``r_t``.

How it hooks into SB3 without copying its loops:

- SB3's ``collect_rollouts`` folds ``gamma V(s_final)`` into the reward of a truncated transition
  *in place* before storing it, so the buffer never holds the raw ``r_t``. A callback that runs
  right after ``env.step`` (before the fold) copies the raw rewards into the rollout buffer
  (:class:`ASRNRolloutBuffer`); only they are recorded for calibration and noised, and the
  bootstrap term stays in the stored reward unchanged (the noise ``r'_t - r_t`` is added to it).
- The rollout buffer's ``compute_returns_and_advantage`` first calls the model's hook, which computes
  ``v`` from the stored values exactly as GAE does and adds the noise; then SB3's own GAE runs.

Calibration counts rollout transitions (``n_steps * n_envs`` per rollout, time-major, environments
in order) and starts with the second rollout: the first is scored by an untrained critic, so its
rewards pass unchanged and unrecorded. With ``VecNormalize`` ASRN sees and noises the normalised
rewards SB3 learns from (bins fixed at calibration time while the normaliser adapts: prefer
``norm_reward=False``). A custom ``rollout_buffer_class`` must derive from :class:`ASRNRolloutBuffer`
(or :class:`ASRNDictRolloutBuffer`); SB3's own buffer classes are replaced by those.

``asrn=None`` (the default) learns exactly like SB3's class, the same weights bit for bit for the same
seed, and so does a model still calibrating (nothing it does touches torch's random stream or the
stored rewards). ``save``/``load`` keep the scheme as JSON inside SB3's zip file.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import A2C, PPO
from stable_baselines3.common.buffers import DictRolloutBuffer, RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback, ConvertCallback

from asrn.learners._sb3 import ASRNCore, TDBatch, check_finite_rewards, with_asrn_signature
from asrn.scheme import ASRNConfig


class _RawRewardsMixin:
    """A rollout buffer that also keeps the raw rewards and calls an ASRN hook before GAE."""

    asrn_hook: Any = None
    """Called as ``hook(buffer, last_values, dones)`` before the returns and advantages are computed."""

    def reset(self) -> None:
        super().reset()  # type: ignore[misc]
        self.raw_rewards = np.zeros((self.buffer_size, self.n_envs), dtype=np.float64)  # type: ignore[attr-defined]
        """The rewards as the environment paid them (before SB3 folds in a truncation's bootstrap)."""

    def compute_returns_and_advantage(self, last_values: th.Tensor, dones: np.ndarray) -> None:
        if self.asrn_hook is not None:
            self.asrn_hook(self, last_values, dones)
        super().compute_returns_and_advantage(last_values, dones)  # type: ignore[misc]


class ASRNRolloutBuffer(_RawRewardsMixin, RolloutBuffer):
    """SB3's :class:`~stable_baselines3.common.buffers.RolloutBuffer` with the raw rewards kept apart."""


class ASRNDictRolloutBuffer(_RawRewardsMixin, DictRolloutBuffer):
    """SB3's :class:`~stable_baselines3.common.buffers.DictRolloutBuffer` with the raw rewards kept apart."""


def _asrn_buffer_class(cls: type | None, observation_space: spaces.Space) -> type:
    if cls is None:
        return ASRNDictRolloutBuffer if isinstance(observation_space, spaces.Dict) else ASRNRolloutBuffer
    if cls is RolloutBuffer:
        return ASRNRolloutBuffer
    if cls is DictRolloutBuffer:
        return ASRNDictRolloutBuffer
    if not issubclass(cls, _RawRewardsMixin):
        raise ValueError(
            f"rollout_buffer_class {cls.__name__} must derive from asrn.learners.onpolicy.ASRNRolloutBuffer "
            "(or ASRNDictRolloutBuffer) so that ASRN sees the raw rewards"
        )
    return cls


class _RawRewardRecorder(BaseCallback):
    """Checks each step's rewards (:func:`~asrn.learners._sb3.check_finite_rewards`) and, with ASRN
    or ``record_td``, copies them into the rollout buffer before SB3 folds the truncation bootstrap in."""

    def __init__(self, keep: bool):
        super().__init__()
        self.keep = keep

    def _on_step(self) -> bool:
        rewards = self.locals["rewards"]
        check_finite_rewards(rewards, self.num_timesteps)
        if self.keep:
            buffer = self.locals["rollout_buffer"]
            buffer.raw_rewards[buffer.pos] = rewards
        return True


class OnPolicyASRN(ASRNCore):
    """Mixin before SB3's PPO or A2C: ASRN between the complete rollout and its returns/advantages."""

    def __init__(self, *args: Any, asrn: ASRNConfig | None = None, record_td: bool = False, **kwargs: Any):
        if "noise_timing" in kwargs:
            raise ValueError(
                f"{type(self).__name__} takes no noise_timing: an on-policy learner noises each rollout transition "
                "once, when the rollout is complete (noise_timing applies to the off-policy learners, ASRNDQN, "
                "ASRNQRDQN, ASRNSAC, ASRNTD3)"
            )
        self._last_td: TDBatch | None = None
        super().__init__(*args, asrn=asrn, record_td=record_td, **kwargs)

    def _setup_model(self) -> None:
        self.rollout_buffer_class = _asrn_buffer_class(self.rollout_buffer_class, self.observation_space)  # type: ignore[has-type]
        super()._setup_model()  # type: ignore[misc]
        self.rollout_buffer.asrn_hook = self._asrn_rollout_end
        self._asrn_setup()

    def _init_callback(self, callback: Any, progress_bar: bool = False) -> BaseCallback:
        if callback is not None and not isinstance(callback, (list, BaseCallback)):
            callback = ConvertCallback(callback)
        user = callback if isinstance(callback, list) else ([] if callback is None else [callback])
        recorder = _RawRewardRecorder(keep=self.asrn_scheme is not None or self.record_td)
        return super()._init_callback([recorder, *user], progress_bar)  # type: ignore[misc]

    def _asrn_rollout_end(self, buffer: Any, last_values: th.Tensor, dones: np.ndarray) -> None:
        """Score the complete rollout (``v = |delta_t|``) and noise its rewards, before GAE."""
        scheme = self.asrn_scheme
        if scheme is None and not self.record_td:
            return
        delta = self._rollout_td(buffer, last_values, dones)
        raw = buffer.raw_rewards
        noise = None
        if scheme is not None and self._n_updates > 0:  # type: ignore[attr-defined]
            noise = self.asrn_noise(np.abs(delta).ravel(), raw.ravel)
        if noise is not None:
            noise = noise.reshape(raw.shape)
            # The stored reward keeps any bootstrap SB3 folded in: only r' - r is added to it.
            buffer.rewards[...] = buffer.rewards.astype(np.float64) + noise
        if self.record_td:
            self._last_td = self._rollout_batch(buffer, delta, raw, noise)

    def _rollout_td(self, buffer: Any, last_values: th.Tensor, dones: np.ndarray) -> np.ndarray:
        """GAE's ``delta_t`` for every transition of the rollout, as SB3 computes it (float32)."""
        values = buffer.values
        next_values = np.empty_like(values)
        next_values[:-1] = values[1:]
        next_values[-1] = last_values.clone().cpu().numpy().flatten()
        next_non_terminal = np.empty_like(values)
        next_non_terminal[:-1] = 1.0 - buffer.episode_starts[1:]
        next_non_terminal[-1] = 1.0 - dones.astype(np.float32)
        return buffer.rewards + self.gamma * next_values * next_non_terminal - values  # type: ignore[attr-defined]

    def _rollout_batch(self, buffer: Any, delta: np.ndarray, raw: np.ndarray, noise: np.ndarray | None) -> TDBatch:
        n = raw.size
        actions = buffer.actions.reshape(n, -1)
        if isinstance(self.action_space, spaces.Discrete):  # type: ignore[attr-defined]
            actions = actions.ravel().astype(np.int64)
        signed = delta.astype(np.float64).ravel()
        rewards = raw.ravel().copy()
        used = rewards if noise is None else rewards + noise.ravel()
        td_used = np.abs(signed) if noise is None else np.abs(signed + noise.ravel())
        return TDBatch(actions=actions, v=np.abs(signed), td_used=td_used, rewards=rewards, rewards_used=used)

    @property
    def last_td(self) -> TDBatch | None:
        """A :class:`~asrn.learners._sb3.TDBatch` of the last complete rollout (``record_td=True``)."""
        return self._last_td


class ASRNPPO(OnPolicyASRN, PPO):
    """Stable-Baselines3 PPO whose rewards are noised by Adaptive Symmetric Reward Noising.

    Takes every argument of :class:`stable_baselines3.PPO`, plus:

    Args:
        asrn: the scheme's settings (:class:`asrn.scheme.ASRNConfig`; ``calibration`` counts rollout
            transitions from the second rollout on, see :mod:`asrn.learners.onpolicy`); ``None``
            turns ASRN off.
        record_td: keep the last rollout's TD errors in :attr:`last_td` (for experiments that plot
            the TD losses of boring and interesting transitions).

    Attributes:
        asrn_scheme: the :class:`asrn.scheme.ASRN` instance (``None`` when off).
        last_td: with ``record_td=True``, a :class:`~asrn.learners._sb3.TDBatch` of the last complete
            rollout, one row per transition (time-major): the action, ``v = |delta_t|`` with the raw
            reward, ``|delta_t|`` with the reward learned from, both rewards.

    ``noise_timing`` is refused by name: a rollout transition is noised once, when its rollout is
    complete.

    >>> model = ASRNPPO("MlpPolicy", "CartPole-v1", asrn=ASRNConfig(calibration=4096), seed=0)  # doctest: +SKIP
    """


class ASRNA2C(OnPolicyASRN, A2C):
    """Stable-Baselines3 A2C whose rewards are noised by Adaptive Symmetric Reward Noising.

    Takes every argument of :class:`stable_baselines3.A2C`, plus:

    Args:
        asrn: the scheme's settings (:class:`asrn.scheme.ASRNConfig`; ``calibration`` counts rollout
            transitions from the second rollout on, see :mod:`asrn.learners.onpolicy`); ``None``
            turns ASRN off.
        record_td: keep the last rollout's TD errors in :attr:`last_td` (for experiments that plot
            the TD losses of boring and interesting transitions).

    Attributes:
        asrn_scheme: the :class:`asrn.scheme.ASRN` instance (``None`` when off).
        last_td: with ``record_td=True``, a :class:`~asrn.learners._sb3.TDBatch` of the last complete
            rollout, one row per transition (time-major): the action, ``v = |delta_t|`` with the raw
            reward, ``|delta_t|`` with the reward learned from, both rewards.

    ``noise_timing`` is refused by name: a rollout transition is noised once, when its rollout is
    complete.

    >>> model = ASRNA2C("MlpPolicy", "CartPole-v1", asrn=ASRNConfig(calibration=500), seed=0)  # doctest: +SKIP
    """


def _extra(*, asrn: ASRNConfig | None = None, record_td: bool = False) -> None:
    """The arguments these classes add to their SB3 parent's."""


with_asrn_signature(ASRNPPO, PPO, _extra)
with_asrn_signature(ASRNA2C, A2C, _extra)

__all__ = ["ASRNA2C", "ASRNDictRolloutBuffer", "ASRNPPO", "ASRNRolloutBuffer"]
