"""The driving experiment's settings: the variants, the fields of its tables, one run's config.

DQN settings: highway-env's documented ``highway-fast-v0`` ones (net_arch [256, 256], learning rate
5e-4, buffer 15000, learning starts 200, batch 32, gamma 0.8, train_freq 1, gradient_steps 1, target
update every 50 steps; SB3's defaults otherwise). :func:`run_settings` names the settings that
determine one run of a variant, which a finished run or a checkpoint is checked against.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

from asrn._validate import check_int, check_real
from asrn.experiments.deep import DeepConfig

ENV_ID = "highway-fast-v0"
DRIVE_VARIANTS = ("none", "uniform", "uniform-matched", "normalized", "asrn")
DEEP_MODULES = ("torch", "stable_baselines3", "highway_env")
"""What the drive needs of the deep extra."""
EPISODE_FIELDS = ("variant", "seed", "episode", "steps", "seconds", "crashed", "return")
EVAL_FIELDS = ("variant", "seed", "step", "episode", "seconds", "crashed", "return")
LAST_EPISODES = 20
"""The metric's window: the longest drive among the last 20 episodes (paper fig 7)."""
BOX = 30
"""The metric's box filter, in episodes (paper fig 7)."""
LAST_EVALUATIONS = 3
"""``eval_mean_seconds`` averages the episodes of a run's last three evaluations."""
TAIL = 100
"""Episodes at the end of a run over which the secondary statistics are taken."""


@dataclass(frozen=True)
class DriveConfig(DeepConfig):
    """One driving run's settings. DQN settings: highway-env's documented ``highway-fast-v0`` ones."""

    duration: int = 100
    """Episode time limit in seconds (highway-env ``duration``)."""
    checkpoint_every: int = 2000
    """Steps between checkpoints."""
    eval_every: int = 5000
    """Steps between greedy evaluations (0: none)."""
    eval_episodes: int = 5
    """Episodes per greedy evaluation."""
    net_width: int = 256
    learning_rate: float = 5e-4
    buffer_size: int = 15000
    learning_starts: int = 200
    batch_size: int = 32
    gamma: float = 0.8
    train_freq: int = 1
    gradient_steps: int = 1
    target_update_interval: int = 50

    def __post_init__(self) -> None:
        super().__post_init__()
        check_int("duration", self.duration, minimum=1, strict=True)
        check_int("checkpoint_every", self.checkpoint_every, minimum=1, strict=True)
        check_int("eval_every", self.eval_every, minimum=0, strict=True)
        check_int("eval_episodes", self.eval_episodes, minimum=1, strict=True)
        for name in ("buffer_size", "batch_size", "train_freq", "gradient_steps", "target_update_interval"):
            check_int(name, getattr(self, name), minimum=1, strict=True)
        check_int("learning_starts", self.learning_starts, minimum=0, strict=True)
        check_real("learning_rate", self.learning_rate, low=0.0, low_open=True)
        check_real("gamma", self.gamma, low=0.0, high=1.0)
        if self.net_depth < 1:
            raise ValueError(f"net_depth must be an integer >= 1, got {self.net_depth}")

    def learned_transitions(self) -> int:
        """Replayed samples over the run: ``batch_size`` per gradient step."""
        updates = max(self.steps - self.learning_starts, 0) * self.gradient_steps // self.train_freq
        return updates * self.batch_size

    def dqn_kwargs(self) -> dict[str, Any]:
        """SB3 DQN's own hyper-parameters."""
        names = ("learning_rate", "buffer_size", "learning_starts", "batch_size", "gamma", "train_freq")
        kwargs = {n: getattr(self, n) for n in names}
        kwargs.update(gradient_steps=self.gradient_steps, target_update_interval=self.target_update_interval)
        return kwargs


SMOKE = DriveConfig(
    steps=80,
    duration=20,
    learning_starts=20,
    buffer_size=500,
    batch_size=8,
    checkpoint_every=40,
    eval_every=40,
    eval_episodes=1,
    net_width=16,
    net_depth=1,
)
"""A seconds-long run of the same code path (``--smoke``)."""


_NOISED = ("asrn", "uniform-matched")
_ONLY_FOR = {
    "uniform_sigma": ("uniform",),
    "matched_sigma": ("uniform-matched",),
    "calibration": _NOISED,
    "n_bins": _NOISED,
    "noise_timing": _NOISED,
}
"""Settings that enter only some variants' runs (a ``none`` run does not depend on ASRN's bins)."""
_NOT_IN_RESULTS = ("checkpoint_every",)
"""Settings that change when files are written, not what is learned."""


def run_settings(variant: str, config: DriveConfig) -> dict[str, Any]:
    """The settings that determine a run of ``variant``: ``config``'s fields, less those it ignores."""
    return {
        k: v
        for k, v in asdict(config).items()
        if k not in _NOT_IN_RESULTS and (k not in _ONLY_FOR or variant in _ONLY_FOR[k])
    }


def settings_changes(recorded: Any, variant: str, config: DriveConfig) -> list[str]:
    """How the settings ``recorded`` with a run (its ``config``) differ from ``config``, one text per
    setting (``"steps 80, asked for 160"``); a setting the record lacks (it predates the field)
    counts at the field's default."""
    if not isinstance(recorded, dict):
        return [f"no settings recorded (got {type(recorded).__name__})"]
    defaults = {f.name: f.default for f in fields(DriveConfig)}
    changes = []
    for key, value in run_settings(variant, config).items():
        old = recorded.get(key, defaults[key])
        if old != value:
            changes.append(f"{key} {old!r}, asked for {value!r}")
    return changes


__all__ = [
    "BOX",
    "DEEP_MODULES",
    "DRIVE_VARIANTS",
    "ENV_ID",
    "EPISODE_FIELDS",
    "EVAL_FIELDS",
    "LAST_EPISODES",
    "LAST_EVALUATIONS",
    "SMOKE",
    "TAIL",
    "DriveConfig",
    "run_settings",
    "settings_changes",
]
