"""The ASRN plumbing shared by every Stable-Baselines3 learner of the package.

Every deep learner hands ASRN the same thing: for each reward it learns from, the raw reward ``r``
and the update magnitude ``v`` it causes under the networks making the update;
it gets back the noise ``r' - r`` to add where the reward enters its target. What differs between
the families is only *where* ``v`` is available:

- DQN, SAC, TD3 (off-policy, :class:`OffPolicyASRN`): inside the gradient step, ``v = |y - Q_1(s,a)|``
  with the algorithm's own target ``y``; the noise is added to ``y`` (``"replay"``) or, once per
  transition, to the stored reward (``"store"``);
- PPO, A2C (on-policy, :mod:`asrn.learners.onpolicy`): when the rollout is complete, ``v = |delta_t|``,
  the one-step TD error of GAE, and the noise is added to the rollout's rewards before the returns
  and advantages are computed.

This module holds what is common: the constructor arguments, the scheme and its noise generator,
the one "raw ``v``, ``r`` in, noise out" step with its calibration accounting, the logger keys
``asrn/...``, the plain-JSON scheme state inside SB3's zip file, and the record of the last learned
batch (:class:`TDBatch`).

Where a subclass has to copy an SB3 method to reach ``v`` inside it, the hash of the copied
method's source is recorded in :data:`SB3_SOURCES`; a test compares it with the installed SB3, so
an SB3 release that changes the loop fails loudly instead of silently diverging.
"""

from __future__ import annotations

import hashlib
import inspect
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import torch as th
from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer

from asrn._validate import check_choice
from asrn.learners.calibration import warn_if_early_fit
from asrn.scheme import ASRN, ASRNConfig

NOISE_TIMINGS = ("replay", "store")
_NOISE_STREAM = 0x5A52  # spawn key that separates the noise stream from other uses of the seed
_LOG_EVERY_BIN = ("stdout",)  # per-bin values go to csv/tensorboard, not to the console table

SB3_SOURCES: dict[str, tuple[str, str]] = {
    # "module:qualname" of an SB3 function -> (sha256 of its source as the asrn code was written
    # against it, stable-baselines3 2.9.2; what to re-check when it changes).
    "stable_baselines3.dqn.dqn:DQN.train": (
        "696507cb4053336a892a34781e07fc6884c8d43673ea5cc7cb463f64e086c17e",
        "ASRNDQN.train is a copy of it: same tensor operations in the same order",
    ),
    "stable_baselines3.sac.sac:SAC.train": (
        "0ac7abe1c18ba7fe1b8a5bbf2b301b6fff4f4573aa02c4342187a953600ce50c",
        "ASRNSAC.train/_gradient_step/_entropy_step/_soft_next_value are a copy of it, in the same order",
    ),
    "stable_baselines3.td3.td3:TD3.train": (
        "4f3638f813b0efba78224a5bf37c407f045c868efa60fcbefc717c02b5ddbc78",
        "ASRNTD3.train/_smoothed_next_value/_delayed_update are a copy of it, in the same order",
    ),
    "sb3_contrib.qrdqn.qrdqn:QRDQN.train": (
        "a6f745272c74831864f8eeeb5b0d5de31c97d168e04d2a29c846ca2b568cfa41",
        "ASRNQRDQN.train/_greedy_next_quantiles are a copy of it (sb3-contrib 2.9.2), in the same order",
    ),
    "stable_baselines3.common.on_policy_algorithm:OnPolicyAlgorithm.collect_rollouts": (
        "07f9eed35d9d7392f6ce287dc9d55aede83d8b0f93d34cb5d643410cdf11e3b7",
        "the on-policy adapter relies on callback.on_step() running after env.step and before the "
        "truncation bootstrap is folded into `rewards`, on the local names `rewards` and `rollout_buffer`, "
        "and on compute_returns_and_advantage being called once the rollout is complete",
    ),
    "stable_baselines3.common.buffers:RolloutBuffer.compute_returns_and_advantage": (
        "1a229ef50a037a1e6ee33544d9817fb9ea41bef6ece3867f00ddf1f1efd6a6a0",
        "OnPolicyASRN._rollout_td computes GAE's delta_t the same way",
    ),
    "stable_baselines3.common.off_policy_algorithm:OffPolicyAlgorithm._store_transition": (
        "3acfadcbf8b1ea11b80e9d54a75bc894112b146c5cb164b26c2d419fbc48ec54",
        "store-time noise changes the reward before it; OffPolicyASRN._store_time_td bootstraps through "
        "truncations as the buffer does",
    ),
}


def source_digest(target: str) -> str:
    """sha256 of the source of ``"module:Qualified.name"`` in the installed SB3."""
    import importlib

    module_name, qualname = target.split(":")
    obj: Any = importlib.import_module(module_name)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    return hashlib.sha256(inspect.getsource(obj).encode()).hexdigest()


class TDBatch(NamedTuple):
    """What the learner last learned from: for inspection and experiments (numpy, one row a sample).

    Off-policy learners fill it per gradient step (the replayed batch), on-policy ones per rollout
    (every transition of it, time-major: row ``t * n_envs + e``).
    """

    actions: np.ndarray
    """Action of each transition (discrete: shape ``(n,)``; continuous: ``(n, action_dim)``)."""
    v: np.ndarray
    """The update magnitude with the raw reward (``|y - Q(s,a)|``, or ``|delta_t|`` on-policy)."""
    td_used: np.ndarray
    """The same with the reward actually learned from (``v`` when nothing was noised)."""
    rewards: np.ndarray
    """The raw rewards."""
    rewards_used: np.ndarray
    """The rewards that entered the target (raw plus the ASRN noise)."""


def noise_generator(seed: int | None) -> np.random.Generator:
    """The ASRN noise generator of a model seeded with ``seed`` (fresh entropy for ``None``)."""
    entropy = None if seed is None else int(seed)
    return np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=(_NOISE_STREAM,)))


def quiet_logger(verbose: int) -> Any:
    """SB3's default logger without its folder: the console table with ``verbose >= 1``, else nothing.

    SB3's own default (no ``tensorboard_log``, no :meth:`set_logger`) creates ``$TMPDIR/SB3-<time>``
    at every ``learn`` even when it writes no file there; this one touches no disk.
    """
    import sys

    from stable_baselines3.common.logger import HumanOutputFormat, Logger

    return Logger(folder=None, output_formats=[HumanOutputFormat(sys.stdout)] if verbose >= 1 else [])


def check_finite_rewards(rewards: Any, step: int) -> None:
    """Refuse a reward that is not a finite number where it arrives, naming it and the step.

    ``rewards`` holds one reward per environment of the step; ``step`` is the learner's
    ``num_timesteps`` once the step is counted. Without this an infinite or NaN reward surfaces
    much later, deep inside torch (a loss or a distribution of NaN), far from its cause.
    """
    r = np.asarray(rewards)
    if np.isfinite(r).all():
        return
    flat = r.ravel()
    env = int(np.flatnonzero(~np.isfinite(flat))[0])
    raise ValueError(
        f"reward {float(flat[env])} from environment {env} at step {step} is not a finite number; "
        "the learner and ASRN need finite rewards (check the environment's reward)"
    )


def with_asrn_signature(cls: type, parent: type, extra: Callable[..., Any]) -> type:
    """Give ``cls`` the signature of ``parent`` plus the keyword-only arguments of ``extra``.

    The classes take ``*args, **kwargs`` and pass them on untouched; this only makes
    ``inspect.signature`` (and so ``help`` and IDEs) show every argument of the SB3 parent.
    """
    base = inspect.signature(parent)
    added = [p for p in inspect.signature(extra).parameters.values() if p.kind is p.KEYWORD_ONLY]
    params = [p for p in base.parameters.values() if p.kind is not p.VAR_KEYWORD]
    var_kw = [p for p in base.parameters.values() if p.kind is p.VAR_KEYWORD]
    names = {p.name for p in params}
    params += [p.replace(kind=p.KEYWORD_ONLY) for p in added if p.name not in names]
    cls.__signature__ = base.replace(parameters=params + var_kw)  # type: ignore[attr-defined]
    return cls


class ASRNCore:
    """Mixin before an SB3 algorithm class: the scheme, its step, its logs and its persistence."""

    asrn_scheme: ASRN | None
    record_td: bool

    def __init__(self, *args: Any, asrn: ASRNConfig | None = None, record_td: bool = False, **kwargs: Any):
        if asrn is not None and not isinstance(asrn, ASRNConfig):
            raise ValueError(f"asrn must be an asrn.scheme.ASRNConfig or None, got {type(asrn).__name__}")
        self.asrn_config = asrn
        self.record_td = bool(record_td)
        self.asrn_scheme = None
        self._asrn_state: dict[str, Any] | None = None
        self._noise_abs_sum, self._noise_count = 0.0, 0
        self._noise_pending: list[np.ndarray] = []
        super().__init__(*args, **kwargs)

    def _asrn_setup(self) -> None:
        """Create the scheme (or restore the saved one, generator state included): end of ``_setup_model``."""
        if self._asrn_state is not None:
            self.asrn_scheme = ASRN.from_state_dict(self._asrn_state)
            self.asrn_config = self.asrn_scheme.config
            self._asrn_state = None
        elif self.asrn_config is not None:
            self.asrn_scheme = ASRN(self.asrn_config, rng=noise_generator(self.seed))  # type: ignore[attr-defined]

    def _setup_learn(self, *args: Any, **kwargs: Any):
        # SB3 configures its default logger here, which creates a folder in $TMPDIR; give it one
        # that writes nowhere instead (a logger the user set, or tensorboard_log, is kept as it is).
        if self._custom_logger or self.tensorboard_log is not None:  # type: ignore[attr-defined]
            return super()._setup_learn(*args, **kwargs)  # type: ignore[misc]
        self._logger = quiet_logger(self.verbose)  # type: ignore[attr-defined]
        self._custom_logger = True
        try:
            return super()._setup_learn(*args, **kwargs)  # type: ignore[misc]
        finally:
            self._custom_logger = False

    # -- the step ----------------------------------------------------------------------------

    def asrn_noise(self, v: np.ndarray, rewards: Callable[[], np.ndarray]) -> np.ndarray | None:
        """The "raw ``v``, ``r`` in, ``r'`` out" step: the noise ``r' - r`` for a batch, in arrival order.

        Args:
            v: the update magnitudes of the batch, 1-D.
            rewards: returns the raw rewards of the batch (called only when the scheme needs them:
                once fitted and frozen, the noise depends on ``v`` alone).

        Returns:
            ``None`` when every reward of the batch passes unchanged (the wait, calibration, the
            reward the fit happens at), else the float64 noise (0 where a reward passed unchanged).
        """
        scheme = self.asrn_scheme
        assert scheme is not None
        if scheme.calibrated and scheme.config.refit == "frozen":
            noise = scheme.frozen_noise(v)
            applied = noise.size
        else:
            r = np.asarray(rewards(), dtype=np.float64)
            before = scheme.noised
            used = np.asarray(scheme(np.asarray(v, dtype=np.float64), r), dtype=np.float64)
            applied = scheme.noised - before
            if not applied:
                return None
            noise = used - r
        # |noise| is summed at the log dump (or every 256 batches), not in the hot path.
        self._noise_pending.append(noise)
        self._noise_count += applied
        if len(self._noise_pending) >= 256:
            self._sum_pending_noise()
        return noise

    def _sum_pending_noise(self) -> None:
        if self._noise_pending:
            self._noise_abs_sum += float(np.abs(np.concatenate(self._noise_pending)).sum())
            self._noise_pending.clear()

    # -- logs --------------------------------------------------------------------------------

    def dump_logs(self, *args: Any, **kwargs: Any) -> None:
        """SB3's log dump, with the scheme's state: recorded here, once per dump, not per update."""
        self._record_asrn()
        super().dump_logs(*args, **kwargs)  # type: ignore[misc]

    def _record_asrn(self) -> None:
        scheme = self.asrn_scheme
        if scheme is None:
            return
        record = self.logger.record  # type: ignore[attr-defined]
        record("asrn/calibrated", int(scheme.calibrated))
        record("asrn/seen", scheme.seen)
        self._sum_pending_noise()
        if self._noise_count:
            record("asrn/mean_abs_noise", self._noise_abs_sum / self._noise_count)
            self._noise_abs_sum, self._noise_count = 0.0, 0
        if scheme.noised:
            record("asrn/noise_rms", scheme.noise_rms)
        if scheme.calibrated:
            for name, values in (("edge", scheme.edges), ("S", scheme.S), ("N", scheme.N)):
                for b, value in enumerate(np.ravel(values)):
                    record(f"asrn/{name}_{b}", float(value), exclude=_LOG_EVERY_BIN)

    # -- persistence -------------------------------------------------------------------------

    def _excluded_save_params(self) -> list[str]:
        # The scheme travels as plain JSON (``_asrn_state``), never pickled.
        excluded = ["asrn_scheme", "asrn_config", "_last_td_tensors", "_last_td", "_noise_pending"]
        return [*super()._excluded_save_params(), *excluded]  # type: ignore[misc]

    def save(self, path: Any, exclude: Any = None, include: Any = None) -> None:
        self._asrn_state = None if self.asrn_scheme is None else self.asrn_scheme.state_dict()
        try:
            super().save(path, exclude=exclude, include=include)  # type: ignore[misc]
        finally:
            self._asrn_state = None


class OffPolicyASRN(ASRNCore):
    """Mixin before an SB3 off-policy class (DQN, SAC, TD3): noise added to the TD target.

    A subclass supplies :meth:`_q1` (``Q_1(s, a)``) and :meth:`_next_value` (what the target
    bootstraps from), used for store-time scoring, and calls :meth:`asrn_target` in its gradient
    step between the target and the loss.
    """

    def __init__(
        self,
        *args: Any,
        asrn: ASRNConfig | None = None,
        noise_timing: str = "replay",
        record_td: bool = False,
        **kwargs: Any,
    ):
        self.noise_timing = check_choice("noise_timing", noise_timing, NOISE_TIMINGS)
        self._last_td_tensors: tuple | None = None
        super().__init__(*args, asrn=asrn, record_td=record_td, **kwargs)
        if self.asrn_config is not None and self.noise_timing == "replay":
            # stacklevel 3: the warning points at the line that built the model.
            warn_if_early_fit(self.asrn_config, self.batch_size, type(self).__name__, stacklevel=3)  # type: ignore[attr-defined]

    def _setup_model(self) -> None:
        super()._setup_model()  # type: ignore[misc]
        self._asrn_setup()
        self._check_supported()

    def _setup_learn(self, *args: Any, **kwargs: Any):
        # The environment may have been replaced by set_env() since construction.
        self._check_supported()
        return super()._setup_learn(*args, **kwargs)  # type: ignore[misc]

    @property
    def _noise_in_train(self) -> bool:
        """Whether the gradient step has anything to add to SB3's (else SB3's own ``train`` runs)."""
        return self.record_td or (self.asrn_scheme is not None and self.noise_timing == "replay")

    def _check_supported(self) -> None:
        if self.asrn_scheme is None or self.noise_timing != "store":
            return
        if getattr(self, "n_steps", 1) > 1:
            raise ValueError(
                "noise_timing='store' supports n_steps=1 only: n-step returns are summed at sample time; "
                "use noise_timing='replay' to noise the n-step return"
            )
        buffer_class = self.replay_buffer_class  # type: ignore[attr-defined]
        if buffer_class not in (ReplayBuffer, DictReplayBuffer):
            raise ValueError(
                f"noise_timing='store' needs a plain ReplayBuffer/DictReplayBuffer, got "
                f"{buffer_class.__name__} (it may rewrite rewards at sample time); use 'replay'"
            )
        if self.env is not None and self._vec_normalize_env is not None:  # type: ignore[attr-defined]
            raise ValueError(
                "noise_timing='store' does not support VecNormalize (the buffer stores original rewards and "
                "normalises them at sample time); use noise_timing='replay'"
            )

    # -- noise at replay time ----------------------------------------------------------------

    def asrn_target(self, data: Any, current_q1: th.Tensor, target_q: th.Tensor) -> th.Tensor:
        """The target the critic learns: ``y' = y + (r' - r)``, ``v = |y - Q_1(s,a)|`` (eq. 4 in the target).

        ``target_q`` is the algorithm's own target built from the raw rewards of ``data`` (a replay
        batch); while nothing is noised it is returned as it is, the very tensor SB3 would use.
        """
        noise = self.asrn_replay_noise(data, current_q1, target_q)
        if noise is None:
            return target_q
        if self._asrn_on_cpu:
            from asrn.learners._kernels import add_noise

            # y' = y + (r' - r) in place: the target is a fresh tensor of this step, used only by the loss.
            add_noise(target_q.numpy(), noise)
            return target_q
        return target_q + th.from_numpy(noise.astype(np.float32).reshape(-1, 1)).to(target_q.device)

    def asrn_replay_noise(self, data: Any, current_q1: th.Tensor, target_q: th.Tensor) -> np.ndarray | None:
        """The noise ``r' - r`` of a replayed batch (``None`` while nothing is noised), recording it for
        :attr:`last_td`: ``v = |y - Q_1(s,a)|`` from two ``(n, 1)`` columns, the target ``y`` built from
        the raw rewards of ``data``. For a learner whose target is not one column (QR-DQN's quantiles),
        pass the column of what its Q-value is (their mean) and add the noise to every entry itself."""
        noise = None
        if self.asrn_scheme is not None and self.noise_timing == "replay":
            if self._asrn_on_cpu:
                # The hot path, at every gradient step: numpy views of the target's own memory and
                # compiled helpers (see asrn.learners._kernels: cold caches make numpy calls dear).
                from asrn.learners._kernels import abs_td

                y = target_q.numpy()
                noise = self.asrn_noise(abs_td(y, current_q1.detach().numpy()), lambda: data.rewards.numpy().ravel())
            else:
                v = (target_q - current_q1.detach()).abs_().view(-1).cpu().numpy()
                noise = self.asrn_noise(v, lambda: data.rewards.view(-1).cpu().numpy())
        if self.record_td:
            # Kept as tensors; turned into numpy only if someone reads ``last_td``.
            raw_target = target_q if noise is None else target_q.clone()
            self._last_td_tensors = (data, current_q1.detach(), raw_target, noise)
        return noise

    @property
    def _asrn_on_cpu(self) -> bool:
        return self.device.type == "cpu"  # type: ignore[attr-defined]

    @property
    def last_td(self) -> TDBatch | None:
        """A :class:`TDBatch` of the last gradient step (``record_td=True``; ``None`` before the first)."""
        if self._last_td_tensors is None:
            return None
        data, q, target, noise = self._last_td_tensors
        with th.no_grad():
            signed = (target - q).cpu().numpy().ravel().astype(np.float64)
            rewards = data.rewards.cpu().numpy().ravel().astype(np.float64)
            actions = data.actions.cpu().numpy()
        actions = actions.ravel() if actions.shape[-1] == 1 and self._discrete_actions else actions
        used = rewards if noise is None else rewards + noise
        td_used = np.abs(signed) if noise is None else np.abs(signed + noise)
        return TDBatch(actions=actions, v=np.abs(signed), td_used=td_used, rewards=rewards, rewards_used=used)

    @property
    def _discrete_actions(self) -> bool:
        from gymnasium import spaces

        return isinstance(self.action_space, spaces.Discrete)  # type: ignore[attr-defined]

    # -- noise at store time -----------------------------------------------------------------

    def _store_transition(
        self,
        replay_buffer: ReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        check_finite_rewards(reward, self.num_timesteps)  # type: ignore[attr-defined]
        scheme = self.asrn_scheme
        if scheme is not None and self.noise_timing == "store" and self.num_timesteps > self.learning_starts:  # type: ignore[attr-defined]
            v = self._store_time_td(buffer_action, new_obs, reward, dones, infos)
            noise = self.asrn_noise(v, lambda: reward)
            if noise is not None:
                reward = (reward + noise).astype(reward.dtype, copy=False)
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)  # type: ignore[misc]

    def _store_time_td(
        self,
        actions: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> np.ndarray:
        """``|y - Q_1(s,a)|`` of the transitions just collected, under the current networks."""
        next_obs = _with_terminal_obs(new_obs, dones, infos)
        # A time-limit truncation is not a terminal state: bootstrap through it, as SB3's buffer does.
        terminal = np.array(
            [bool(d) and not info.get("TimeLimit.truncated", False) for d, info in zip(dones, infos, strict=True)],
            dtype=np.float32,
        )
        policy = self.policy  # type: ignore[attr-defined]
        device = self.device  # type: ignore[attr-defined]
        with th.no_grad():
            obs_t = policy.obs_to_tensor(self._last_obs)[0]  # type: ignore[attr-defined]
            next_t = policy.obs_to_tensor(next_obs)[0]
            act_t = th.as_tensor(np.asarray(actions).reshape(len(reward), -1), device=device)
            q = self._q1(obs_t, act_t).flatten()
            next_v = self._next_value(next_t).flatten()
            term_t = th.as_tensor(terminal, device=device)
            r_t = th.as_tensor(reward, dtype=th.float32, device=device)
            y = r_t + (1.0 - term_t) * self.gamma * next_v  # type: ignore[attr-defined]
        return (y - q).abs().cpu().numpy().astype(np.float64)

    def _q1(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """``Q_1(s, a)``, shape ``(n, 1)``."""
        raise NotImplementedError

    def _next_value(self, next_obs: th.Tensor) -> th.Tensor:
        """What the target bootstraps from at ``s'``, shape ``(n, 1)`` (``y = r + gamma (1 - done) this``)."""
        raise NotImplementedError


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
