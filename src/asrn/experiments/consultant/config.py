"""The consultant experiment's settings: the table of algorithms, and one run's config.

:data:`ALGORITHMS` is the one place where each learner's hyper-parameters live. They were chosen
so that the plain learner learns the task at all: with the interesting choice's reward made
deterministic (``sigma_interesting = 0``, the sanity check ``asrn consultant --sigma 0``) the
plain learner prefers it on most seeds, so that a failure at ``sigma_interesting = 10`` is the
variance's doing, not the learner's. Everything else is Stable-Baselines3's defaults. They are
not tuned to any outcome at sigma 10.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from asrn._validate import check_choice, check_int, check_real
from asrn.experiments.deep import DeepConfig, check_variant, config_part

_OFF_POLICY_CONTROLS = ("none", "uniform", "uniform-matched", "normalized", "asrn")
CHOICES = ("boring", "interesting")
"""The deep bandit's two choices, in the order of every per-choice table."""


@dataclass(frozen=True)
class Algorithm:
    """One learner of the consultant experiment: its env, budget and SB3 hyper-parameters."""

    learner: str
    """The asrn class (:mod:`asrn.learners`)."""
    env: str
    """``"discrete"`` (:class:`~asrn.envs.deep_bandit.DeepBanditEnv`) or ``"continuous"``
    (:class:`~asrn.envs.deep_bandit.ContinuousDeepBanditEnv`)."""
    steps: int
    """Environment steps of training."""
    hyper: Mapping[str, Any]
    """Keyword arguments of the SB3 class (besides ``gamma``, the net and the seed)."""
    smoke: Mapping[str, Any]
    """What ``--smoke`` changes in ``hyper`` so that a few hundred steps still train."""
    variants: tuple[str, ...] = _OFF_POLICY_CONTROLS
    variant_policy: Mapping[str, Mapping[str, Any]] = field(default_factory=lambda: MappingProxyType({}))
    """Policy keyword arguments of a variant's own learner (QR-DQN's number of quantiles)."""

    @property
    def on_policy(self) -> bool:
        return "n_steps" in self.hyper


def _frozen(**kwargs: Any) -> Mapping[str, Any]:
    return MappingProxyType(dict(kwargs))


ALGORITHMS: Mapping[str, Algorithm] = MappingProxyType(
    {
        "dqn": Algorithm(
            "ASRNDQN",
            "discrete",
            steps=6000,
            hyper=_frozen(
                learning_rate=1e-3,
                buffer_size=2000,
                learning_starts=500,
                batch_size=32,
                train_freq=4,
                target_update_interval=250,
                exploration_fraction=0.5,
                exploration_final_eps=0.02,
            ),
            smoke=_frozen(learning_starts=50, buffer_size=300, target_update_interval=20),
            variants=(*_OFF_POLICY_CONTROLS, "qrdqn"),
            # 50 quantiles resolve this reward distribution; sb3-contrib's default 200 costs 8x the time here.
            variant_policy=MappingProxyType({"qrdqn": _frozen(n_quantiles=50)}),
        ),
        "ppo": Algorithm(
            "ASRNPPO",
            "discrete",
            steps=10240,
            hyper=_frozen(learning_rate=3e-4, n_steps=256, batch_size=64, n_epochs=10),
            smoke=_frozen(n_steps=64, batch_size=32, n_epochs=2),
        ),
        "a2c": Algorithm(
            "ASRNA2C",
            "discrete",
            steps=10000,
            hyper=_frozen(learning_rate=7e-4, n_steps=5),
            smoke=_frozen(),
        ),
        "sac": Algorithm(
            "ASRNSAC",
            "continuous",
            steps=3000,
            hyper=_frozen(learning_rate=1e-3, buffer_size=10000, learning_starts=500, batch_size=64),
            smoke=_frozen(learning_starts=50, buffer_size=300),
        ),
        "td3": Algorithm(
            "ASRNTD3",
            "continuous",
            steps=4000,
            hyper=_frozen(learning_rate=1e-3, buffer_size=10000, learning_starts=500, batch_size=64),
            smoke=_frozen(learning_starts=50, buffer_size=300),
        ),
    }
)
"""Algorithm name -> its settings. Shared by every algorithm: gamma 0.9 (the paper's bandits), a
64 x 64 MLP (small nets keep SAC/TD3 near 300 steps/s), one environment, CPU."""

ALGO_NAMES = tuple(ALGORITHMS)
SMOKE_STEPS = 256
"""Environment steps of a ``--smoke`` run (four PPO rollouts of 64)."""


@dataclass(frozen=True)
class ConsultantConfig(DeepConfig):
    """One consultant run. Every field is a plain scalar, so that a sweep can set it."""

    algo: str = "dqn"
    """A key of :data:`ALGORITHMS`."""
    steps: int = 0
    """Environment steps of training; 0: the algorithm's own (:data:`ALGORITHMS`)."""
    smoke: bool = False
    """A seconds-long run of the same code path: :data:`SMOKE_STEPS` steps, a small net, the
    algorithm's ``smoke`` settings."""
    n_features: int = 8
    """Length of the random observation."""
    mu_boring: float = 0.0
    mu_interesting: float = 1.0
    sigma_interesting: float = 10.0
    """The interesting choice's reward std (the boring one is deterministic); 0: the sanity check."""
    episode_length: int = 100
    gamma: float = 0.9
    """As in the paper's bandit experiments."""
    curve_points: int = 50
    """Points of the TD-loss curves (each averages the learned transitions of ``steps / curve_points``
    environment steps)."""
    eval_observations: int = 1000
    """Fresh observations on which the final greedy policy is judged."""

    def __post_init__(self) -> None:
        check_choice("algo", self.algo, ALGO_NAMES)
        check_int("steps", self.steps, minimum=0, strict=True)
        if self.steps == 0:
            object.__setattr__(self, "steps", SMOKE_STEPS if self.smoke else ALGORITHMS[self.algo].steps)
        if self.smoke:
            object.__setattr__(self, "net_width", min(self.net_width, 16))
            object.__setattr__(self, "curve_points", min(self.curve_points, 8))
            object.__setattr__(self, "eval_observations", min(self.eval_observations, 64))
        super().__post_init__()
        check_int("n_features", self.n_features, minimum=1, strict=True)
        check_int("episode_length", self.episode_length, minimum=1, strict=True)
        check_int("curve_points", self.curve_points, minimum=1, strict=True)
        check_int("eval_observations", self.eval_observations, minimum=1, strict=True)
        check_real("mu_boring", self.mu_boring)
        check_real("mu_interesting", self.mu_interesting)
        check_real("sigma_interesting", self.sigma_interesting, low=0.0)
        check_real("gamma", self.gamma, low=0.0, high=1.0)
        if self.curve_points > self.steps:
            raise ValueError(f"curve_points must be <= steps ({self.steps}), got {self.curve_points}")

    @property
    def algorithm(self) -> Algorithm:
        return ALGORITHMS[self.algo]

    def hyper(self) -> dict[str, Any]:
        """The SB3 keyword arguments of this run (``gamma`` included)."""
        algo = self.algorithm
        out = {**algo.hyper, **(algo.smoke if self.smoke else {})}
        out["gamma"] = self.gamma
        return out

    def learned_transitions(self) -> int:
        """What ASRN's K counts over the run: replayed samples off-policy (``batch_size`` per gradient
        step), rollout transitions from the second rollout on on-policy (the first rollout is
        scored by an untrained critic)."""
        h = self.hyper()
        if self.algorithm.on_policy:
            return max(self.steps - h["n_steps"], 0)
        updates = max(self.steps - h.get("learning_starts", 100), 0) // h.get("train_freq", 1)
        return updates * h.get("batch_size", 256)

    def env_kwargs(self) -> dict[str, Any]:
        return {
            "n_features": self.n_features,
            "mu_boring": self.mu_boring,
            "mu_interesting": self.mu_interesting,
            "sigma_interesting": self.sigma_interesting,
            "episode_length": self.episode_length,
        }

    def check_variant(self, variant: str) -> str:
        """``variant`` if this algorithm offers it and its settings are complete."""
        return check_variant(variant, self, self.algorithm.variants)


def curve_columns(points: int) -> list[str]:
    """Result columns of the TD-loss curves: ``td_boring_00 ..``, then ``td_interesting_00 ..``."""
    width = len(str(points - 1))
    return [f"td_{c}_{k:0{width}d}" for c in CHOICES for k in range(points)]


def interesting_choices(actions: np.ndarray, continuous: bool) -> np.ndarray:
    """Boolean per action: the interesting choice (action 1; a continuous action >= 0)."""
    from asrn.envs.deep_bandit import BOUNDARY, INTERESTING

    a = np.asarray(actions)
    if continuous:
        return a.reshape(len(a), -1)[:, 0] >= BOUNDARY
    return a.reshape(-1).astype(np.int64) == INTERESTING


@dataclass(frozen=True)
class ConsultantParams(ConsultantConfig):
    """A sweep unit of the consultant experiment: a run's settings plus its variant."""

    variant: str = "asrn"
    """``none``, ``uniform``, ``uniform-matched`` (needs ``matched_sigma``), ``normalized``, ``asrn``,
    or (DQN only) ``qrdqn``."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self.check_variant(self.variant)

    def config(self) -> ConsultantConfig:
        return config_part(self, ConsultantConfig)


__all__ = [
    "ALGORITHMS",
    "ALGO_NAMES",
    "CHOICES",
    "SMOKE_STEPS",
    "Algorithm",
    "ConsultantConfig",
    "ConsultantParams",
    "curve_columns",
    "interesting_choices",
]
