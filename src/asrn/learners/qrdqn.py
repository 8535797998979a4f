"""ASRN for quantile-regression DQN: a drop-in subclass of sb3-contrib's :class:`~sb3_contrib.QRDQN`.

Needs the ``deep`` extra (``pip install 'asrn[deep]'``: torch, stable-baselines3, sb3-contrib).

QR-DQN learns ``n_quantiles`` quantiles ``theta_j(s, a)`` of the return; its Q-value is their mean.
Its target is a set of quantiles, ``y_j = r + gamma^k (1 - done) theta'_j(s', a*)`` with ``a*`` the
action of the largest mean under the target network, so the reward enters every ``y_j`` alike. The
update magnitude ASRN bins is that of the Q-value,

    v = |mean_j y_j - mean_j theta_j(s, a)|,

with the raw reward, and the noise ``r' - r`` is added to every target quantile: the target
distribution is shifted by the noise, as the reward would shift it. :meth:`ASRNQRDQN.train` is
sb3-contrib's loop with the same tensor operations in the same order (its source is pinned in
:data:`asrn.learners._sb3.SB3_SOURCES`); with nothing to add (ASRN off, ``record_td`` off, or
``noise_timing="store"``) sb3-contrib's own ``train`` runs. Noise timing, calibration (in learned
transitions: ``batch_size`` per gradient step at replay), ``n_steps``, ``VecNormalize`` and
save/load behave as for :mod:`asrn.learners.dqn`.
"""

from __future__ import annotations

import numpy as np
import torch as th
from sb3_contrib import QRDQN
from sb3_contrib.common.utils import quantile_huber_loss

from asrn.learners._sb3 import OffPolicyASRN, with_asrn_signature
from asrn.scheme import ASRNConfig


class ASRNQRDQN(OffPolicyASRN, QRDQN):
    """sb3-contrib QRDQN whose rewards are noised by Adaptive Symmetric Reward Noising.

    Takes every argument of :class:`sb3_contrib.QRDQN`, plus:

    Args:
        asrn: the scheme's settings (:class:`asrn.scheme.ASRNConfig`; ``calibration`` counts learned
            transitions: ``batch_size`` per gradient step with the default timing); ``None``: off.
        noise_timing: ``"replay"`` (default: fresh noise at every replay) or ``"store"`` (once per
            transition, when stored).
        record_td: keep the last gradient step's batch for :attr:`last_td`.

    Attributes:
        asrn_scheme: the :class:`asrn.scheme.ASRN` instance (``None`` when off).
        last_td: with ``record_td=True``, a :class:`~asrn.learners._sb3.TDBatch` of the last gradient
            step, one row per replayed sample: ``v = |y - Q(s,a)|`` with ``Q`` the mean of the
            quantiles and ``y`` the mean of the target quantiles, with the raw reward and with the one
            learned from.
    """

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """sb3-contrib's QR-DQN update, with the target quantiles shifted by the ASRN noise at replay."""
        if not self._noise_in_train:
            return super().train(gradient_steps, batch_size)
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)

        losses = []
        for _ in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
            with th.no_grad():
                next_quantiles = self._greedy_next_quantiles(replay_data.next_observations, batch_size)
                target_quantiles = replay_data.rewards + (1 - replay_data.dones) * discounts * next_quantiles
            current_quantiles = self.quantile_net(replay_data.observations)
            actions = replay_data.actions[..., None].long().expand(batch_size, self.n_quantiles, 1)
            current_quantiles = th.gather(current_quantiles, dim=2, index=actions).squeeze(dim=2)
            target_quantiles = self._noised_quantiles(replay_data, current_quantiles, target_quantiles)

            loss = quantile_huber_loss(current_quantiles, target_quantiles, sum_over_quantiles=True)
            losses.append(loss.item())
            self.policy.optimizer.zero_grad()
            loss.backward()
            if self.max_grad_norm is not None:
                th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", np.mean(losses))

    def _greedy_next_quantiles(self, next_obs: th.Tensor, n: int) -> th.Tensor:
        """``theta'_j(s', a*)``, ``a*`` the action of the largest mean quantile under the target network."""
        next_quantiles = self.quantile_net_target(next_obs)
        greedy = next_quantiles.mean(dim=1, keepdim=True).argmax(dim=2, keepdim=True)
        greedy = greedy.expand(n, self.n_quantiles, 1)
        return next_quantiles.gather(dim=2, index=greedy).squeeze(dim=2)

    def _noised_quantiles(self, data, current: th.Tensor, target: th.Tensor) -> th.Tensor:
        """The target quantiles, each shifted by the noise of its sample (unchanged while nothing is noised)."""
        q = current.detach().mean(dim=1, keepdim=True)
        y = target.mean(dim=1, keepdim=True)
        noise = self.asrn_replay_noise(data, q, y)
        if noise is None:
            return target
        return target + th.from_numpy(noise.astype(np.float32).reshape(-1, 1)).to(target.device)

    # -- store-time scoring (OffPolicyASRN) --------------------------------------------------

    def _q1(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        return th.gather(self.quantile_net(obs).mean(dim=1), dim=1, index=actions.long())

    def _next_value(self, next_obs: th.Tensor) -> th.Tensor:
        n = len(next(iter(next_obs.values()))) if isinstance(next_obs, dict) else len(next_obs)
        return self._greedy_next_quantiles(next_obs, n).mean(dim=1, keepdim=True)


def _extra(*, asrn: ASRNConfig | None = None, noise_timing: str = "replay", record_td: bool = False) -> None:
    """The arguments this class adds to sb3-contrib's."""


with_asrn_signature(ASRNQRDQN, QRDQN, _extra)

__all__ = ["ASRNQRDQN"]
