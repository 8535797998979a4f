"""ASRN for any Stable-Baselines3 or sb3-contrib off-policy algorithm with a replay buffer.

Needs the ``deep`` extra (``pip install 'asrn[deep]'``).

:func:`asrn_off_policy` turns an off-policy algorithm class into its ASRN subclass, taking the
same ``asrn=``, ``noise_timing=`` and ``record_td=`` arguments as :class:`~asrn.learners.ASRNDQN`:

- DQN, QR-DQN, SAC and TD3, and a subclass of one of them that keeps its gradient step (DDPG is
  TD3's): the dedicated class (:class:`~asrn.learners.ASRNDQN`, :class:`~asrn.learners.ASRNQRDQN`,
  :class:`~asrn.learners.ASRNSAC`, :class:`~asrn.learners.ASRNTD3`), whose own copy of the step
  computes ``v`` inside it;
- any other (sb3-contrib's TQC and CrossQ, a class of your own): noise in the replayed batch.
  Every SB3 target is ``y = r + gamma^k (1 - done) * next``, so adding the noise to the sampled
  rewards adds it to the target, ``y' = y + (r' - r)``, without copying the algorithm's loop. Each
  batch the algorithm samples is scored first, under the networks that then learn from it:
  ``v = |y - Q_1(s, a)|`` with ``Q_1`` and the bootstrap value ``next`` given by two functions,
  ``q1(model, obs, actions)`` and ``next_value(model, next_obs)``, each returning an ``(n, 1)``
  tensor. They are built in for the families it knows (see :func:`value_functions`); pass your
  own for others. Scoring is one extra forward pass per gradient step, in evaluation mode (batch
  norm and dropout as at inference, their statistics untouched), with torch's random state saved
  and restored: the algorithm's own random stream, and so its weights while ASRN calibrates, are
  those of the parent class. Where the target draws a next action (SAC-like), ``v`` is scored with
  a draw of its own, not the step's.

The same two functions score a transition when it is stored (``noise_timing="store"``).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from asrn.learners._sb3 import OffPolicyASRN, with_asrn_signature
from asrn.scheme import ASRNConfig

ValueFn = Callable[..., th.Tensor]
_CLASSES: dict[tuple[Any, ...], type] = {}


def asrn_off_policy(
    algorithm: type,
    *,
    q1: ValueFn | None = None,
    next_value: ValueFn | None = None,
) -> type:
    """The ASRN subclass of an off-policy algorithm class (the same class for the same arguments).

    Args:
        algorithm: a subclass of SB3's ``OffPolicyAlgorithm`` (``sb3_contrib.TQC``, say).
        q1: ``q1(model, obs, actions) -> (n, 1)``: the first critic's ``Q(s, a)`` (for a
            distributional critic, the mean of its first critic's quantiles).
        next_value: ``next_value(model, next_obs) -> (n, 1)``: what the target bootstraps from at
            ``s'``, so that ``y = r + gamma^k (1 - done) next_value``.
            Both default to the built-in ones of the algorithm's family; give both or neither.

    Raises:
        ValueError: ``algorithm`` is not an off-policy algorithm class, or it is of no family this
            knows and ``q1``/``next_value`` are not given.

    >>> from sb3_contrib import TQC  # doctest: +SKIP
    >>> ASRNTQC = asrn_off_policy(TQC)  # doctest: +SKIP
    >>> model = ASRNTQC("MlpPolicy", "Pendulum-v1", asrn=ASRNConfig(calibration=20_000))  # doctest: +SKIP
    """
    if not (isinstance(algorithm, type) and issubclass(algorithm, OffPolicyAlgorithm)):
        raise ValueError(
            f"asrn_off_policy needs an off-policy algorithm class (a subclass of SB3's OffPolicyAlgorithm, "
            f"such as sb3_contrib.TQC), got {algorithm!r}"
        )
    if issubclass(algorithm, OffPolicyASRN):
        raise ValueError(f"{algorithm.__name__} already has ASRN")
    if (q1 is None) != (next_value is None):
        raise ValueError("give both q1 and next_value, or neither (the built-in ones of the algorithm's family)")
    key = (algorithm, q1, next_value)
    if key not in _CLASSES:
        _CLASSES[key] = _make_class(algorithm, q1, next_value)
    return _CLASSES[key]


def _dedicated(algorithm: type) -> type | None:
    """The dedicated ASRN class whose copied gradient step is ``algorithm``'s own, if any."""
    from stable_baselines3 import DQN, SAC, TD3

    from asrn.learners.dqn import ASRNDQN
    from asrn.learners.sac import ASRNSAC
    from asrn.learners.td3 import ASRNTD3

    pairs: list[tuple[type, type]] = [(DQN, ASRNDQN), (SAC, ASRNSAC), (TD3, ASRNTD3)]
    try:
        from sb3_contrib import QRDQN

        from asrn.learners.qrdqn import ASRNQRDQN

        pairs.append((QRDQN, ASRNQRDQN))
    except ModuleNotFoundError:  # sb3-contrib is optional here
        pass
    for parent, cls in pairs:
        if issubclass(algorithm, parent) and algorithm.train is parent.train:
            return cls
    return None


def _make_class(algorithm: type, q1: ValueFn | None, next_value: ValueFn | None) -> type:
    name = f"ASRN{algorithm.__name__}"
    dedicated = _dedicated(algorithm) if q1 is None else None
    if dedicated is algorithm or (dedicated is not None and dedicated.__bases__[-1] is algorithm):
        return dedicated
    if dedicated is not None:
        cls = type(name, (dedicated, algorithm), {"__doc__": dedicated.__doc__, "__module__": __name__})
    else:
        builtin = q1 is None
        if builtin:
            q1, next_value = value_functions()
        attrs = {"_asrn_q1_fn": staticmethod(q1), "_asrn_next_fn": staticmethod(next_value), "_asrn_builtin": builtin}
        attrs["__module__"] = __name__
        attrs["__doc__"] = _DOC.format(parent=f"{algorithm.__module__}.{algorithm.__qualname__}")
        cls = type(name, (SampledNoiseASRN, algorithm), attrs)
    return with_asrn_signature(cls, algorithm, _extra)


_DOC = """{parent} whose rewards are noised by Adaptive Symmetric Reward Noising (noise in the replayed batch).

    Made by :func:`asrn.learners.asrn_off_policy`; takes every argument of its parent, plus
    ``asrn`` (:class:`asrn.scheme.ASRNConfig`, ``calibration`` in learned transitions: ``batch_size``
    per gradient step with the default timing; ``None``: off), ``noise_timing`` (``"replay"`` or
    ``"store"``) and ``record_td`` (keep :attr:`last_td`, the last scored batch).
    """


class SampledNoiseASRN(OffPolicyASRN):
    """Mixin before an SB3 off-policy class: each replayed batch scored and its rewards noised when sampled."""

    _asrn_q1_fn: ValueFn
    _asrn_next_fn: ValueFn
    _asrn_builtin: bool = False

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """The parent's gradient steps, each learning from a batch whose rewards carry the ASRN noise."""
        if not self._noise_in_train:
            return super().train(gradient_steps, batch_size)  # type: ignore[misc]
        buffer = self.replay_buffer  # type: ignore[attr-defined]
        own = buffer.__dict__.get("sample")  # an instance's own sampler (a test's) is kept
        buffer.sample = self._noised_sampler(buffer.sample)
        try:
            return super().train(gradient_steps, batch_size)  # type: ignore[misc]
        finally:
            if own is None:
                del buffer.sample
            else:
                buffer.sample = own

    def _noised_sampler(self, sample: Callable[..., Any]) -> Callable[..., Any]:
        def noised_sample(batch_size: int, env: Any = None) -> Any:
            data = sample(batch_size, env=env)
            with th.no_grad(), _scoring(self.policy, self.device):  # type: ignore[attr-defined]
                q = self._q1(data.observations, data.actions)
                discounts = data.discounts if getattr(data, "discounts", None) is not None else self.gamma  # type: ignore[attr-defined]
                y = data.rewards + (1 - data.dones) * discounts * self._next_value(data.next_observations)
            noise = self.asrn_replay_noise(data, q, y)
            if noise is None:
                return data
            rewards = data.rewards + th.from_numpy(noise.astype(np.float32).reshape(-1, 1)).to(data.rewards.device)
            return data._replace(rewards=rewards)

        return noised_sample

    def _setup_model(self) -> None:
        super()._setup_model()
        if self._asrn_builtin:
            _family(self)  # a family without built-in value functions is refused now, not at the first batch

    def _store_time_td(self, *args: Any) -> np.ndarray:
        with _scoring(self.policy, self.device):  # type: ignore[attr-defined]
            return super()._store_time_td(*args)

    def _q1(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        return self._asrn_q1_fn(self, obs, actions).reshape(-1, 1)

    def _next_value(self, next_obs: th.Tensor) -> th.Tensor:
        return self._asrn_next_fn(self, next_obs).reshape(-1, 1)


@contextlib.contextmanager
def _scoring(policy: th.nn.Module, device: th.device) -> Iterator[None]:
    """Evaluation mode and a forked torch random state, both restored as they were."""
    modes = [(m, m.training) for m in policy.modules()]
    policy.train(False)
    try:
        with th.random.fork_rng(devices=[device.index or 0] if device.type == "cuda" else []):
            yield
    finally:
        for module, mode in modes:
            module.training = mode


# -- the built-in value functions ------------------------------------------------------------


def value_functions() -> tuple[ValueFn, ValueFn]:
    """The built-in ``(q1, next_value)``, for the algorithm families told apart by their networks:

    - ``quantile_net`` (QR-DQN): the mean quantile of ``a``; at ``s'`` the largest mean under the target net;
    - ``q_net`` (DQN): ``Q(s, a)``; ``max_a' Q_target(s', a')``;
    - a ``critic`` with ``actor_target`` (TD3, DDPG): ``Q_1(s, a)``; ``min_i Q_target_i(s', mu_target(s') + eps)``
      with TD3's clipped smoothing noise;
    - a ``critic`` with a stochastic ``actor`` (SAC, TQC, CrossQ): ``Q_1(s, a)`` (TQC: the mean of its
      first critic's quantiles); ``min_i Q_target_i(s', a') - alpha log pi(a'|s')`` with ``a' ~ pi``
      (TQC: the mean of the quantiles it keeps; CrossQ, which has no target critic: its critic).

    A model of no such family is refused when it is built (``ValueError``).
    """
    return _family_q1, _family_next_value


def _family(model: Any) -> str:
    if hasattr(model, "quantile_net"):
        return "qrdqn"
    if hasattr(model, "q_net"):
        return "dqn"
    if hasattr(model, "critic") and hasattr(model, "actor_target"):
        return "td3"
    if hasattr(model, "critic") and hasattr(getattr(model, "actor", None), "action_log_prob"):
        return "tqc" if hasattr(model, "top_quantiles_to_drop_per_net") else "sac"
    raise ValueError(
        f"asrn_off_policy knows no value functions for {type(model).__name__}: give q1(model, obs, actions) and "
        "next_value(model, next_obs), each returning an (n, 1) tensor"
    )


def _family_q1(model: Any, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
    family = _family(model)
    if family == "qrdqn":
        return th.gather(model.quantile_net(obs).mean(dim=1), dim=1, index=actions.long())
    if family == "dqn":
        return th.gather(model.q_net(obs), dim=1, index=actions.long())
    if family == "tqc":
        return model.critic(obs, actions.float())[:, 0].mean(dim=1, keepdim=True)
    return model.critic(obs, actions.float())[0]


def _family_next_value(model: Any, next_obs: th.Tensor) -> th.Tensor:
    family = _family(model)
    if family == "qrdqn":
        quantiles = model.quantile_net_target(next_obs).mean(dim=1)
        return quantiles.max(dim=1, keepdim=True).values
    if family == "dqn":
        return model.q_net_target(next_obs).max(dim=1, keepdim=True).values
    if family == "td3":
        mu = model.actor_target(next_obs)
        clip = model.target_noise_clip
        noise = th.randn_like(mu).mul_(model.target_policy_noise).clamp_(-clip, clip)
        q = th.cat(model.critic_target(next_obs, (mu + noise).clamp(-1, 1)), dim=1)
        return q.min(dim=1, keepdim=True).values
    actions, log_prob = model.actor.action_log_prob(next_obs)
    ent_coef = th.exp(model.log_ent_coef.detach()) if model.log_ent_coef is not None else model.ent_coef_tensor
    critic = getattr(model, "critic_target", None)
    critic = model.critic if critic is None else critic
    if family == "tqc":
        n = actions.shape[0]
        kept = model.critic.quantiles_total - model.top_quantiles_to_drop_per_net * model.critic.n_critics
        quantiles, _ = th.sort(critic(next_obs, actions).reshape(n, -1))
        value = quantiles[:, :kept].mean(dim=1, keepdim=True)
    else:
        value = th.cat(critic(next_obs, actions), dim=1).min(dim=1, keepdim=True).values
    return value - ent_coef * log_prob.reshape(-1, 1)


def _extra(*, asrn: ASRNConfig | None = None, noise_timing: str = "replay", record_td: bool = False) -> None:
    """The arguments the class adds to its parent's."""


__all__ = ["SampledNoiseASRN", "asrn_off_policy", "value_functions"]
