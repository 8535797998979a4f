"""ASRN for deep Q-learning: a drop-in subclass of Stable-Baselines3's :class:`~stable_baselines3.DQN`.

Needs the ``deep`` extra (``pip install "asrn[deep]"``: torch and stable-baselines3).

The network analogue of the tabular update magnitude ``v_t = |alpha * delta_t|`` (paper eq. 1) is
the TD error of a learned transition under the current networks,

    v = |y - Q(s, a)|,   y = r + gamma^k (1 - done) max_a' Q_target(s', a'),

computed with the raw reward (a constant step size does not move quantile bins, so ``alpha`` is
left out). ASRN calibrates on the first ``K`` such pairs ``(v, r)``, fits its bins once (paper
eqs. 2-3) and from then on replaces every reward by ``r' ~ Normal(r, N_b^2)`` (eq. 4), ``b`` the
bin of the transition's ``v``. The scheme is :class:`asrn.scheme.ASRN`, the very code the tabular
learner uses; this module only supplies ``v`` and ``r`` and puts ``r'`` into the TD target.

When the noise is drawn (``noise_timing``) is a choice the paper leaves open:

``"replay"`` (default)
    Every time a transition is replayed in a training batch, ``v`` is its TD error in that batch and
    a fresh ``r'`` is drawn for the target; the buffer keeps the raw reward. "Learned transitions"
    are the replayed samples, ``batch_size`` per gradient step. This is the default because it is
    the direct analogue of the tabular scheme: the bin is chosen by the update actually being made,
    under the networks making it, and each update of a boring transition gets its own noise, so its
    loss stays as high as an interesting one's for the whole run. A noise sample frozen into the
    buffer is instead a fixed per-transition offset that the network can partly fit over the many
    replays of that transition, and its bin was chosen by the networks of the moment it was stored.
``"store"``
    Once per transition, when it enters the replay buffer: ``v`` is its TD error under the networks
    of that moment (one extra forward pass per environment step), and the buffer stores ``r'``, as if
    the environment had paid it. Calibration uses the first ``K`` transitions stored once learning
    has started (``learning_starts``); earlier ones were scored by an untrained network and pass
    unchanged and unrecorded.

Supported and refused setups:

- vectorised environments: yes, the transitions of one step go to ASRN in environment order;
- ``n_steps > 1`` (SB3's n-step returns): with ``"replay"``, the "reward" ASRN sees and noises is the
  discounted n-step sum that the target uses, and ``gamma^k`` is the discount SB3 returns for each
  sample, so the bins are those of the n-step TD error. ``"store"`` with ``n_steps > 1`` is refused
  (the buffer sums single rewards at sample time, so a noise drawn per step would neither be the
  fitted ``N_b`` nor be binned by the error of the update);
- ``VecNormalize``: with ``"replay"``, ASRN acts on the normalised rewards the target is built from
  (its bins and ``S_b`` are in normalised units, fixed at calibration time while the normaliser keeps
  adapting; prefer ``norm_reward=False`` or a frozen normaliser). ``"store"`` with ``VecNormalize`` is
  refused (the buffer stores the original reward and normalises at sample time);
- a custom ``replay_buffer_class`` that rewrites rewards at sample time (``HerReplayBuffer``) works
  with ``"replay"`` only.

Rebooted ASRN (the remedies of the follow-up paper, Noulawe Tchamanbe and Melatagia Yonta, 2021): with
``refit="periodic"``, pass ``callback=asrn.learners.sb3_reboot.RebootCallback(epsilon=True, alpha_factor=0.5)``
to ``learn`` to restart the exploration schedule and scale the learning rate at each reboot of the scheme.

``ASRNDQN(..., asrn=None)`` (the default) learns exactly like ``DQN``: the same weights, bit for bit,
for the same seed. ``save``/``load`` keep the fitted ASRN state (config, counters, calibration buffer,
bins and its generator state) as plain JSON inside SB3's zip file, and training continues from it.
The noise generator is a :class:`numpy.random.Generator` derived from the model's ``seed``.
"""

from __future__ import annotations

import numpy as np
import torch as th
from stable_baselines3 import DQN
from torch.nn import functional as F

from asrn.learners._sb3 import NOISE_TIMINGS, OffPolicyASRN, TDBatch, noise_generator, with_asrn_signature
from asrn.scheme import ASRNConfig


class ASRNDQN(OffPolicyASRN, DQN):
    """Stable-Baselines3 DQN whose rewards are noised by Adaptive Symmetric Reward Noising.

    Takes every argument of :class:`stable_baselines3.DQN`, plus:

    Args:
        asrn: the scheme's settings (:class:`asrn.scheme.ASRNConfig`; ``calibration`` counts learned
            transitions, see the module docstring); ``None`` turns ASRN off.
        noise_timing: ``"replay"`` (default: fresh noise at every replay) or ``"store"`` (once per
            transition, when stored).
        record_td: keep the last gradient step's batch for :attr:`last_td` (for experiments that plot
            TD losses; off by default because it keeps the batch alive between steps).

    Attributes:
        asrn_scheme: the :class:`asrn.scheme.ASRN` instance (``None`` when off).
        last_td: with ``record_td=True``, a :class:`~asrn.learners._sb3.TDBatch` of the last gradient
            step, one row per replayed sample: the action, ``v = |y - Q(s,a)|`` with the raw reward,
            ``|y' - Q(s,a)|`` with the reward learned from, both rewards.

    >>> model = ASRNDQN("MlpPolicy", "CartPole-v1", asrn=ASRNConfig(calibration=5000), seed=0)  # doctest: +SKIP
    """

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """SB3's DQN update, with the TD target built from the ASRN reward when noising at replay.

        With nothing to add (ASRN off, ``record_td`` off, or ``noise_timing="store"``) this is SB3's own
        ``train``; otherwise every tensor operation that touches the weights is the one SB3 performs,
        in the same order, so that a model still calibrating has weights identical to ``DQN``'s.
        """
        if not self._noise_in_train:
            return super().train(gradient_steps, batch_size)
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)

        losses = []
        for _ in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
            with th.no_grad():
                next_q_values = self._next_value(replay_data.next_observations)
                target_q_values = replay_data.rewards + (1 - replay_data.dones) * discounts * next_q_values
            current_q_values = self._q1(replay_data.observations, replay_data.actions)
            target_q_values = self.asrn_target(replay_data, current_q_values, target_q_values)

            loss = F.smooth_l1_loss(current_q_values, target_q_values)
            losses.append(loss.item())
            self.policy.optimizer.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", np.mean(losses))

    def _q1(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        return th.gather(self.q_net(obs), dim=1, index=actions.long())

    def _next_value(self, next_obs: th.Tensor) -> th.Tensor:
        next_q_values, _ = self.q_net_target(next_obs).max(dim=1)
        return next_q_values.reshape(-1, 1)


def _extra(*, asrn: ASRNConfig | None = None, noise_timing: str = "replay", record_td: bool = False) -> None:
    """The arguments this class adds to SB3's."""


with_asrn_signature(ASRNDQN, DQN, _extra)

__all__ = ["ASRNDQN", "NOISE_TIMINGS", "TDBatch", "noise_generator"]
