"""ASRN for soft actor-critic: a drop-in subclass of Stable-Baselines3's :class:`~stable_baselines3.SAC`.

Needs the ``deep`` extra (``pip install "asrn[deep]"``: torch and stable-baselines3).

What ASRN bins is the TD error of the first critic under the target SAC's own critic loss uses,

    v = |y - Q_1(s, a)|,   y = r + gamma^k (1 - done) (min_i Q_target_i(s', a') - alpha log pi(a'|s')),

with ``a' ~ pi(.|s')`` the very next action the gradient step samples (from torch's global random
stream, inside ``train()``), ``alpha`` the entropy coefficient of that step and ``gamma^k`` the
discount SB3 returns per sample. Both critics then learn from ``y' = y + (r' - r)``. Because ``a'``
is drawn inside the step, ``v`` can only be computed there: :meth:`ASRNSAC.train` is SB3's loop,
restructured into small methods with the same tensor operations in the same order, and a test
pins the installed SB3's ``SAC.train`` source (``asrn.learners._sb3.SB3_SOURCES``) so that a change
of it is noticed. With nothing to add (ASRN off, ``record_td`` off, or ``noise_timing="store"``)
SB3's own ``train`` runs.

Noise timing, vectorised environments, ``n_steps``, ``VecNormalize`` and the ``"store"`` option
(its ``v`` from a next action drawn with torch's random state saved and restored, so the training
stream is untouched) behave as for :mod:`asrn.learners.dqn`.
"""

from __future__ import annotations

import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from asrn.learners._sb3 import OffPolicyASRN, with_asrn_signature
from asrn.scheme import ASRNConfig


class ASRNSAC(OffPolicyASRN, SAC):
    """Stable-Baselines3 SAC whose rewards are noised by Adaptive Symmetric Reward Noising.

    Takes every argument of :class:`stable_baselines3.SAC`, plus:

    Args:
        asrn: the scheme's settings (:class:`asrn.scheme.ASRNConfig`; ``calibration`` counts learned
            transitions: ``batch_size`` per gradient step with the default timing); ``None``: off.
        noise_timing: ``"replay"`` (default: fresh noise at every replay) or ``"store"`` (once per
            transition, when stored).
        record_td: keep the last gradient step's batch for :attr:`last_td` (for experiments that plot
            the TD losses of boring and interesting transitions).

    Attributes:
        asrn_scheme: the :class:`asrn.scheme.ASRN` instance (``None`` when off).
        last_td: with ``record_td=True``, a :class:`~asrn.learners._sb3.TDBatch` of the last gradient
            step, one row per replayed sample: the action, ``v = |y - Q_1(s,a)|`` with the raw
            reward, ``|y' - Q_1(s,a)|`` with the reward learned from, both rewards.

    >>> model = ASRNSAC("MlpPolicy", "Pendulum-v1", asrn=ASRNConfig(calibration=5000), seed=0)  # doctest: +SKIP
    """

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """SB3's SAC update, with the critics' target built from the ASRN reward when noising at replay."""
        if not self._noise_in_train:
            return super().train(gradient_steps, batch_size)
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers += [self.ent_coef_optimizer]
        self._update_learning_rate(optimizers)
        logs: dict[str, list[float]] = {"ent_coef_loss": [], "ent_coef": [], "actor_loss": [], "critic_loss": []}
        for gradient_step in range(gradient_steps):
            self._gradient_step(batch_size, logs)
            if gradient_step % self.target_update_interval == 0:
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        for key in ("ent_coef", "actor_loss", "critic_loss"):
            self.logger.record(f"train/{key}", np.mean(logs[key]))
        if len(logs["ent_coef_loss"]) > 0:
            self.logger.record("train/ent_coef_loss", np.mean(logs["ent_coef_loss"]))

    def _gradient_step(self, batch_size: int, logs: dict[str, list[float]]) -> None:
        replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
        discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
        if self.use_sde:
            self.actor.reset_noise()
        actions_pi, log_prob = self.actor.action_log_prob(replay_data.observations)
        log_prob = log_prob.reshape(-1, 1)
        ent_coef = self._entropy_step(log_prob, logs)
        with th.no_grad():
            next_q_values = self._soft_next_value(replay_data.next_observations, ent_coef)
            target_q_values = replay_data.rewards + (1 - replay_data.dones) * discounts * next_q_values
        current_q_values = self.critic(replay_data.observations, replay_data.actions)
        target_q_values = self.asrn_target(replay_data, current_q_values[0], target_q_values)

        critic_loss = 0.5 * sum(F.mse_loss(current_q, target_q_values) for current_q in current_q_values)
        assert isinstance(critic_loss, th.Tensor)
        logs["critic_loss"].append(critic_loss.item())
        self.critic.optimizer.zero_grad()
        critic_loss.backward()
        self.critic.optimizer.step()

        q_values_pi = th.cat(self.critic(replay_data.observations, actions_pi), dim=1)
        min_qf_pi, _ = th.min(q_values_pi, dim=1, keepdim=True)
        actor_loss = (ent_coef * log_prob - min_qf_pi).mean()
        logs["actor_loss"].append(actor_loss.item())
        self.actor.optimizer.zero_grad()
        actor_loss.backward()
        self.actor.optimizer.step()

    def _entropy_step(self, log_prob: th.Tensor, logs: dict[str, list[float]]) -> th.Tensor:
        """The entropy coefficient of this step (its value before its own update), and that update."""
        ent_coef_loss = None
        if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
            ent_coef = th.exp(self.log_ent_coef.detach())
            assert isinstance(self.target_entropy, float)
            ent_coef_loss = -(self.log_ent_coef * (log_prob + self.target_entropy).detach()).mean()
            logs["ent_coef_loss"].append(ent_coef_loss.item())
        else:
            ent_coef = self.ent_coef_tensor
        logs["ent_coef"].append(ent_coef.item())
        if ent_coef_loss is not None and self.ent_coef_optimizer is not None:
            self.ent_coef_optimizer.zero_grad()
            ent_coef_loss.backward()
            self.ent_coef_optimizer.step()
        return ent_coef

    def _soft_next_value(self, next_obs: th.Tensor, ent_coef: th.Tensor) -> th.Tensor:
        """``min_i Q_target_i(s', a') - alpha log pi(a'|s')`` with ``a' ~ pi(.|s')`` (SAC's target)."""
        next_actions, next_log_prob = self.actor.action_log_prob(next_obs)
        next_q_values = th.cat(self.critic_target(next_obs, next_actions), dim=1)
        next_q_values, _ = th.min(next_q_values, dim=1, keepdim=True)
        return next_q_values - ent_coef * next_log_prob.reshape(-1, 1)

    # -- store-time scoring (OffPolicyASRN) --------------------------------------------------

    def _q1(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        return self.critic.q1_forward(obs, actions.float())

    def _next_value(self, next_obs: th.Tensor) -> th.Tensor:
        ent_coef = th.exp(self.log_ent_coef.detach()) if self.log_ent_coef is not None else self.ent_coef_tensor
        with th.random.fork_rng(devices=_cuda_devices(self.device)):
            return self._soft_next_value(next_obs, ent_coef)


def _cuda_devices(device: th.device) -> list[int]:
    """The CUDA devices whose random state a store-time draw must leave as it found it."""
    return [device.index or 0] if device.type == "cuda" else []


def _extra(*, asrn: ASRNConfig | None = None, noise_timing: str = "replay", record_td: bool = False) -> None:
    """The arguments this class adds to SB3's."""


with_asrn_signature(ASRNSAC, SAC, _extra)

__all__ = ["ASRNSAC"]
