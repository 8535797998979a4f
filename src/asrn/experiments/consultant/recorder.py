"""The TD-loss curves of a consultant run: a Stable-Baselines3 callback (needs the deep extra)."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

from asrn.experiments.consultant.config import interesting_choices


class TDCurveRecorder(BaseCallback):
    """Mean TD loss of the learned boring and of the learned interesting transitions, per stretch of
    ``steps / points`` environment steps.

    Reads the learner's :attr:`last_td` after every gradient step (off-policy) or complete rollout
    (on-policy). With ``probe_seed`` (QR-DQN, which keeps no record) it computes the TD error of the
    mean of the quantiles on a replay batch of its own after every gradient step instead.
    """

    def __init__(self, steps: int, points: int, continuous: bool, probe_seed: int | None = None):
        super().__init__()
        self.steps = steps
        self.points = points
        self.continuous = continuous
        self.probe_rng = None if probe_seed is None else np.random.default_rng(probe_seed)
        self.sums = np.zeros((2, points))
        self.counts = np.zeros((2, points), dtype=np.int64)
        self._updates_seen = 0

    def _point(self) -> int:
        return min(self.num_timesteps * self.points // self.steps, self.points - 1)

    def _add(self, td: np.ndarray, actions: np.ndarray) -> None:
        interesting = interesting_choices(actions, self.continuous)
        k = self._point()
        for c, mask in enumerate((~interesting, interesting)):
            self.sums[c, k] += float(td[mask].sum())
            self.counts[c, k] += int(mask.sum())

    def _on_step(self) -> bool:
        model = self.model
        if isinstance(model, OnPolicyAlgorithm) or model._n_updates == self._updates_seen:
            return True
        self._updates_seen = model._n_updates
        if self.probe_rng is not None:
            self._add(*_quantile_mean_td(model, self.probe_rng))
        else:
            batch = model.last_td
            if batch is not None:
                self._add(batch.td_used, batch.actions)
        return True

    def _on_rollout_end(self) -> None:
        if isinstance(self.model, OnPolicyAlgorithm):
            batch = self.model.last_td
            if batch is not None:
                self._add(batch.td_used, batch.actions)

    def curves(self) -> np.ndarray:
        """``(2, points)``: boring then interesting; NaN where no such transition was learned."""
        return np.divide(self.sums, self.counts, out=np.full(self.sums.shape, np.nan), where=self.counts > 0)

    def interesting_share(self, last: int) -> float:
        """Fraction of the learned transitions of the last ``last`` points that were interesting."""
        c = self.counts[:, -last:].sum(axis=1)
        return float(c[1] / c.sum()) if c.sum() else float("nan")


def _quantile_mean_td(model: Any, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``|mean_j y_j - mean_j theta_j(s, a)|`` of QR-DQN on ``batch_size`` transitions of its buffer.

    The buffer's arrays are read directly (its ``sample`` draws from the global numpy generator,
    which would change the learner's own stream); one environment, no memory optimisation.
    """
    buf = model.replay_buffer
    upper = buf.buffer_size if buf.full else buf.pos
    idx = rng.integers(0, upper, size=model.batch_size)
    obs = th.as_tensor(buf.observations[idx, 0], device=model.device)
    next_obs = th.as_tensor(buf.next_observations[idx, 0], device=model.device)
    actions = buf.actions[idx, 0].reshape(-1).astype(np.int64)
    rewards = th.as_tensor(buf.rewards[idx, 0], device=model.device)
    not_done = th.as_tensor(1.0 - buf.dones[idx, 0] * (1.0 - buf.timeouts[idx, 0]), device=model.device)
    with th.no_grad():
        next_means = model.quantile_net_target(next_obs).mean(dim=1)  # (batch, actions)
        target = rewards + not_done * model.gamma * next_means.max(dim=1).values
        current = model.quantile_net(obs).mean(dim=1)[th.arange(len(idx)), th.as_tensor(actions)]
    return (target - current).abs().cpu().numpy().astype(np.float64), actions


__all__ = ["TDCurveRecorder"]
