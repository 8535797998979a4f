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

``ASRNDQN(..., asrn=None)`` (the default) learns exactly like ``DQN``: the same weights, bit for bit,
for the same seed. ``save``/``load`` keep the fitted ASRN state (config, counters, calibration buffer,
bins and its generator state) as plain JSON inside SB3's zip file, and training continues from it.
The noise generator is a :class:`numpy.random.Generator` derived from the model's ``seed``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer
from torch.nn import functional as F

from asrn._validate import check_choice
from asrn.scheme import ASRN, ASRNConfig

NOISE_TIMINGS = ("replay", "store")
_NOISE_STREAM = 0x5A52  # spawn key that separates the noise stream from other uses of the seed
_LOG_EVERY_BIN = ("stdout",)  # per-bin values go to csv/tensorboard, not to the console table


class TDBatch(NamedTuple):
    """What the last gradient step learned: for inspection and experiments (numpy, one row a sample)."""

    actions: np.ndarray
    """Action of each sampled transition."""
    v: np.ndarray
    """``|y - Q(s,a)|`` with the raw reward: the update magnitude ASRN bins by."""
    td_used: np.ndarray
    """``|y' - Q(s,a)|`` with the reward actually learned from (``v`` when nothing was noised)."""
    rewards: np.ndarray
    """The raw rewards of the batch."""
    rewards_used: np.ndarray
    """The rewards that entered the target."""


def noise_generator(seed: int | None) -> np.random.Generator:
    """The ASRN noise generator of a model seeded with ``seed`` (fresh entropy for ``None``)."""
    entropy = None if seed is None else int(seed)
    return np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=(_NOISE_STREAM,)))


class ASRNDQN(DQN):
    """Stable-Baselines3 DQN whose rewards are noised by Adaptive Symmetric Reward Noising.

    Takes every argument of :class:`stable_baselines3.DQN`, plus:

    Args:
        asrn: the scheme's settings (:class:`asrn.scheme.ASRNConfig`; ``calibration`` counts learned
            transitions, see the module docstring); ``None`` turns ASRN off.
        noise_timing: ``"replay"`` (default: fresh noise at every replay) or ``"store"`` (once per
            transition, when stored).
        record_td: keep the last gradient step's batch for :attr:`last_td` (for experiments that
            plot TD losses; off by default because it keeps the batch alive between steps).

    Attributes:
        asrn_scheme: the :class:`asrn.scheme.ASRN` instance (``None`` when off).
        last_td: a :class:`TDBatch` for the last gradient step (with ``record_td=True``).

    >>> model = ASRNDQN("MlpPolicy", "CartPole-v1", asrn=ASRNConfig(calibration=5000), seed=0)  # doctest: +SKIP
    """

    def __init__(
        self,
        *args: Any,
        asrn: ASRNConfig | None = None,
        noise_timing: str = "replay",
        record_td: bool = False,
        **kwargs: Any,
    ):
        if asrn is not None and not isinstance(asrn, ASRNConfig):
            raise ValueError(f"asrn must be an asrn.scheme.ASRNConfig or None, got {type(asrn).__name__}")
        self.asrn_config = asrn
        self.noise_timing = check_choice("noise_timing", noise_timing, NOISE_TIMINGS)
        self.record_td = bool(record_td)
        self.asrn_scheme: ASRN | None = None
        self._asrn_state: dict[str, Any] | None = None
        self._last_td_tensors: tuple | None = None
        self._last_used: np.ndarray | None = None
        self._noise_sum, self._noise_count = 0.0, 0
        super().__init__(*args, **kwargs)

    # -- set-up ----------------------------------------------------------------------------------

    def _setup_model(self) -> None:
        super()._setup_model()
        if self._asrn_state is not None:
            # Loading: continue from the saved scheme, generator state included.
            self.asrn_scheme = ASRN.from_state_dict(self._asrn_state)
            self.asrn_config = self.asrn_scheme.config
            self._asrn_state = None
        elif self.asrn_config is not None:
            self.asrn_scheme = ASRN(self.asrn_config, rng=noise_generator(self.seed))
        self._check_supported()

    def _check_supported(self) -> None:
        if self.asrn_scheme is None or self.noise_timing != "store":
            return
        # SB3 < 2.7 has no n-step returns (no ``n_steps`` attribute): 1-step.
        if getattr(self, "n_steps", 1) > 1:
            raise ValueError(
                "noise_timing='store' supports n_steps=1 only: n-step returns are summed at sample time; "
                "use noise_timing='replay' to noise the n-step return"
            )
        if self.replay_buffer_class not in (ReplayBuffer, DictReplayBuffer):
            raise ValueError(
                f"noise_timing='store' needs a plain ReplayBuffer/DictReplayBuffer, got "
                f"{self.replay_buffer_class.__name__} (it may rewrite rewards at sample time); use 'replay'"
            )
        if self.env is not None and self._vec_normalize_env is not None:
            raise ValueError(
                "noise_timing='store' does not support VecNormalize (the buffer stores original rewards and "
                "normalises them at sample time); use noise_timing='replay'"
            )

    def _setup_learn(self, *args: Any, **kwargs: Any):
        # The environment may have been replaced by set_env() since construction.
        self._check_supported()
        return super()._setup_learn(*args, **kwargs)

    # -- noise at store time ---------------------------------------------------------------------

    def _store_transition(
        self,
        replay_buffer: ReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        scheme = self.asrn_scheme
        if scheme is not None and self.noise_timing == "store" and self.num_timesteps > self.learning_starts:
            v = self._store_time_td(buffer_action, new_obs, reward, dones, infos)
            noised_before = scheme.noised
            used = np.asarray(scheme(v, reward), dtype=np.float64)
            if scheme.noised > noised_before:
                self._count_noise(used - reward, scheme.noised - noised_before)
            reward = used.astype(reward.dtype, copy=False)
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)

    def _store_time_td(
        self,
        actions: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> np.ndarray:
        """``|y - Q(s,a)|`` of the transitions just collected, under the current networks."""
        next_obs = _with_terminal_obs(new_obs, dones, infos)
        # A time-limit truncation is not a terminal state: bootstrap through it, as SB3's buffer does.
        terminal = np.array(
            [bool(d) and not info.get("TimeLimit.truncated", False) for d, info in zip(dones, infos, strict=True)],
            dtype=np.float32,
        )
        with th.no_grad():
            obs_t = self.policy.obs_to_tensor(self._last_obs)[0]
            next_t = self.policy.obs_to_tensor(next_obs)[0]
            act_t = th.as_tensor(np.asarray(actions).reshape(-1, 1), device=self.device).long()
            q = th.gather(self.q_net(obs_t), dim=1, index=act_t).flatten()
            next_q = self.q_net_target(next_t).max(dim=1).values
            term_t = th.as_tensor(terminal, device=self.device)
            r_t = th.as_tensor(reward, dtype=th.float32, device=self.device)
            y = r_t + (1.0 - term_t) * self.gamma * next_q
        return (y - q).abs().cpu().numpy().astype(np.float64)

    # -- training --------------------------------------------------------------------------------

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """SB3's DQN update, with the TD target built from the ASRN reward when noising at replay.

        With ASRN off this is SB3's own ``train``; while ASRN is still calibrating every tensor
        operation that touches the weights is the one SB3 performs, in the same order, so the
        weights are identical to :class:`stable_baselines3.DQN`'s.
        """
        replay = self.asrn_scheme is not None and self.noise_timing == "replay"
        if not replay and not self.record_td:
            # Nothing to add to the update: SB3's own code, untouched.
            return super().train(gradient_steps, batch_size)
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)

        losses = []
        for _ in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = getattr(replay_data, "discounts", None)
            discounts = discounts if discounts is not None else self.gamma
            with th.no_grad():
                next_q_values, _ = self.q_net_target(replay_data.next_observations).max(dim=1)
                next_q_values = next_q_values.reshape(-1, 1)
                bootstrap = (1 - replay_data.dones) * discounts * next_q_values
                target_q_values = replay_data.rewards + bootstrap

            current_q_values = th.gather(self.q_net(replay_data.observations), dim=1, index=replay_data.actions.long())
            raw_target = target_q_values
            if replay:
                target_q_values = self._noised_target(replay_data, current_q_values, target_q_values, bootstrap)
            if self.record_td:
                # Kept as tensors; turned into numpy only if someone reads ``last_td``.
                self._last_td_tensors = (replay_data, current_q_values.detach(), raw_target, target_q_values)

            loss = F.smooth_l1_loss(current_q_values, target_q_values)
            losses.append(loss.item())
            self.policy.optimizer.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", np.mean(losses))

    @property
    def last_td(self) -> TDBatch | None:
        """A :class:`TDBatch` of the last gradient step (``None`` before the first)."""
        if self._last_td_tensors is None:
            return None
        data, q, raw_target, target = self._last_td_tensors
        with th.no_grad():
            v = (raw_target - q).abs().cpu().numpy().ravel().astype(np.float64)
            td_used = (target - q).abs().cpu().numpy().ravel().astype(np.float64)
            rewards = data.rewards.cpu().numpy().ravel().astype(np.float64)
        return TDBatch(
            actions=data.actions.cpu().numpy().ravel(),
            v=v,
            td_used=td_used,
            rewards=rewards,
            rewards_used=self._last_used if self._last_used is not None else rewards,
        )

    def _noised_target(self, data: Any, current_q: th.Tensor, target_q: th.Tensor, bootstrap: th.Tensor) -> th.Tensor:
        """The TD target with ASRN rewards: ``y' = r' + gamma^k (1 - done) max Q_target`` (eq. 4 in the target)."""
        scheme = self.asrn_scheme
        assert scheme is not None
        with th.no_grad():
            v = (target_q - current_q).abs_().view(-1).cpu().numpy()
        if scheme.calibrated and scheme.config.refit == "frozen":
            # The hot path of every update once calibrated: eq. 4 alone, r' = r + N_b z, drawn by
            # the scheme's own frozen_noise (the same draws and counts as calling the scheme) and
            # added to y = r + bootstrap directly.
            if not math.isfinite(float(v.sum())):
                raise ValueError("TD errors must be finite (the Q-network diverged)")
            noise = scheme.frozen_noise(v)
            self._noise_sum += float(np.abs(noise).sum())
            self._noise_count += v.size
            if self.record_td:
                self._last_used = data.rewards.view(-1).cpu().numpy() + noise
            noise_t = th.from_numpy(noise.astype(np.float32)).to(self.device).view(-1, 1)
            return target_q + noise_t
        rewards = data.rewards.view(-1).cpu().numpy()
        noised_before = scheme.noised
        used = scheme(v, rewards)
        if scheme.noised == noised_before:
            self._last_used = None
            return target_q  # calibrating, or the reward at which the fit happens: SB3's target, untouched
        self._last_used = used
        self._count_noise(used - rewards, scheme.noised - noised_before)
        r_used = th.as_tensor(used, dtype=data.rewards.dtype, device=self.device).view(-1, 1)
        return r_used + bootstrap

    def _count_noise(self, noise: np.ndarray, applied: int) -> None:
        """Accumulate ``|noise|`` over the ``applied`` rewards that were noised (zeros elsewhere)."""
        self._noise_sum += float(np.abs(noise).sum())
        self._noise_count += applied

    def dump_logs(self) -> None:
        """SB3's log dump, with the scheme's state: recorded here, once per dump, not per update."""
        self._record_asrn()
        super().dump_logs()

    def _record_asrn(self) -> None:
        scheme = self.asrn_scheme
        if scheme is None:
            return
        self.logger.record("asrn/calibrated", int(scheme.calibrated))
        self.logger.record("asrn/seen", scheme.seen)
        self.logger.record("asrn/noise_rms", scheme.noise_rms)
        if self._noise_count:
            self.logger.record("asrn/mean_abs_noise", self._noise_sum / self._noise_count)
            self._noise_sum, self._noise_count = 0.0, 0
        if scheme.calibrated:
            for name, values in (("edge", scheme.edges), ("S", scheme.S), ("N", scheme.N)):
                for b, value in enumerate(np.ravel(values)):
                    self.logger.record(f"asrn/{name}_{b}", float(value), exclude=_LOG_EVERY_BIN)

    # -- persistence -----------------------------------------------------------------------------

    def _excluded_save_params(self) -> list[str]:
        # The scheme travels as plain JSON (``_asrn_state``), never pickled.
        return [*super()._excluded_save_params(), "asrn_scheme", "asrn_config", "_last_td_tensors", "_last_used"]

    def save(self, path: Any, exclude: Any = None, include: Any = None) -> None:
        self._asrn_state = None if self.asrn_scheme is None else self.asrn_scheme.state_dict()
        try:
            super().save(path, exclude=exclude, include=include)
        finally:
            self._asrn_state = None


def _with_terminal_obs(
    new_obs: np.ndarray | dict[str, np.ndarray], dones: np.ndarray, infos: list[dict[str, Any]]
) -> np.ndarray | dict[str, np.ndarray]:
    """``new_obs`` with the true last observation of every finished episode (VecEnvs auto-reset)."""
    if isinstance(new_obs, dict):
        out_d = {k: np.array(v, copy=True) for k, v in new_obs.items()}
        for i, done in enumerate(dones):
            terminal = infos[i].get("terminal_observation") if done else None
            if terminal is not None:
                for k in out_d:
                    out_d[k][i] = terminal[k]
        return out_d
    out = np.array(new_obs, copy=True)
    for i, done in enumerate(dones):
        terminal = infos[i].get("terminal_observation") if done else None
        if terminal is not None:
            out[i] = terminal
    return out


__all__ = ["ASRNDQN", "NOISE_TIMINGS", "TDBatch", "noise_generator"]
