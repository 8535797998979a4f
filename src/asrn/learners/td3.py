"""ASRN for TD3: a drop-in subclass of Stable-Baselines3's :class:`~stable_baselines3.TD3`.

Needs the ``deep`` extra (``pip install "asrn[deep]"``: torch and stable-baselines3).

What ASRN bins is the TD error of the first critic under TD3's own target,

    v = |y - Q_1(s, a)|,   y = r + gamma^k (1 - done) min_i Q_target_i(s', clip(mu_target(s') + eps)),

with ``eps`` the clipped target-smoothing noise the gradient step draws (from torch's global random
stream, inside ``train()``). Both critics learn from ``y' = y + (r' - r)``. As for SAC
(:mod:`asrn.learners.sac`), ``v`` exists only inside the step, so :meth:`ASRNTD3.train` is SB3's
loop with the same tensor operations in the same order, pinned by a test on the installed SB3's
``TD3.train`` source; with nothing to add, SB3's own ``train`` runs.
"""

from __future__ import annotations

import numpy as np
import torch as th
from stable_baselines3 import TD3
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from asrn.learners._sb3 import OffPolicyASRN, with_asrn_signature
from asrn.learners.sac import _cuda_devices
from asrn.scheme import ASRNConfig


class ASRNTD3(OffPolicyASRN, TD3):
    """Stable-Baselines3 TD3 whose rewards are noised by Adaptive Symmetric Reward Noising.

    Takes every argument of :class:`stable_baselines3.TD3`, plus:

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

    >>> model = ASRNTD3("MlpPolicy", "Pendulum-v1", asrn=ASRNConfig(calibration=5000), seed=0)  # doctest: +SKIP
    """

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """SB3's TD3 update, with the critics' target built from the ASRN reward when noising at replay."""
        if not self._noise_in_train:
            return super().train(gradient_steps, batch_size)
        self.policy.set_training_mode(True)
        self._update_learning_rate([self.actor.optimizer, self.critic.optimizer])
        actor_losses: list[float] = []
        critic_losses: list[float] = []
        for _ in range(gradient_steps):
            self._n_updates += 1
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
            with th.no_grad():
                next_q_values = self._smoothed_next_value(replay_data.next_observations, replay_data.actions)
                target_q_values = replay_data.rewards + (1 - replay_data.dones) * discounts * next_q_values
            current_q_values = self.critic(replay_data.observations, replay_data.actions)
            target_q_values = self.asrn_target(replay_data, current_q_values[0], target_q_values)

            critic_loss = sum(F.mse_loss(current_q, target_q_values) for current_q in current_q_values)
            assert isinstance(critic_loss, th.Tensor)
            critic_losses.append(critic_loss.item())
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()
            if self._n_updates % self.policy_delay == 0:
                actor_losses.append(self._delayed_update(replay_data.observations))

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        if len(actor_losses) > 0:
            self.logger.record("train/actor_loss", np.mean(actor_losses))
        self.logger.record("train/critic_loss", np.mean(critic_losses))

    def _smoothed_next_value(self, next_obs: th.Tensor, like_actions: th.Tensor) -> th.Tensor:
        """``min_i Q_target_i(s', clip(mu_target(s') + clip(eps)))``: TD3's target, smoothing noise drawn here."""
        noise = like_actions.clone().data.normal_(0, self.target_policy_noise)
        noise = noise.clamp(-self.target_noise_clip, self.target_noise_clip)
        next_actions = (self.actor_target(next_obs) + noise).clamp(-1, 1)
        next_q_values = th.cat(self.critic_target(next_obs, next_actions), dim=1)
        next_q_values, _ = th.min(next_q_values, dim=1, keepdim=True)
        return next_q_values

    def _delayed_update(self, obs: th.Tensor) -> float:
        """The actor step and the target networks' soft update, every ``policy_delay`` critic steps."""
        actor_loss = -self.critic.q1_forward(obs, self.actor(obs)).mean()
        self.actor.optimizer.zero_grad()
        actor_loss.backward()
        self.actor.optimizer.step()
        polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
        polyak_update(self.actor.parameters(), self.actor_target.parameters(), self.tau)
        polyak_update(self.critic_batch_norm_stats, self.critic_batch_norm_stats_target, 1.0)
        polyak_update(self.actor_batch_norm_stats, self.actor_batch_norm_stats_target, 1.0)
        return actor_loss.item()

    # -- store-time scoring (OffPolicyASRN) --------------------------------------------------

    def _q1(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        return self.critic.q1_forward(obs, actions.float())

    def _next_value(self, next_obs: th.Tensor) -> th.Tensor:
        n = len(next(iter(next_obs.values()))) if isinstance(next_obs, dict) else len(next_obs)
        like = th.zeros((n, *self.action_space.shape), device=self.device)
        with th.random.fork_rng(devices=_cuda_devices(self.device)):
            return self._smoothed_next_value(next_obs, like)


def _extra(*, asrn: ASRNConfig | None = None, noise_timing: str = "replay", record_td: bool = False) -> None:
    """The arguments this class adds to SB3's."""


with_asrn_signature(ASRNTD3, TD3, _extra)

__all__ = ["ASRNTD3"]
