"""The reboot hook of the Stable-Baselines3 adapters (rebooted ASRN, carried over to deep RL).

With ``refit="periodic"`` the scheme of an ASRN model (:class:`asrn.learners.dqn.ASRNDQN` and the
other adapters: ``model.asrn_scheme``) starts its procedure over every ``period`` learned rewards:
a reboot (:mod:`asrn.learners.reboot`). :class:`RebootCallback` makes the learner act at the same
moments, as the follow-up's tabular learner does:

- ``epsilon=True`` (DQN only): its exploration schedule restarts, from its start value, as if
  training began at the reboot (SB3's ``exploration_schedule`` read at a shifted progress);
- ``alpha_factor``: every learning rate the model's schedule gives is multiplied by this factor
  once more at each reboot (SB3's ``lr_schedule``, which ``_update_learning_rate`` applies to the
  optimisers at the next gradient step).

The scheme is consulted inside the gradient steps, so a reboot is seen at the first environment
step after the gradient step in which it happened: the callback runs after each environment step,
before DQN updates its exploration rate. Needs the ``deep`` extra.

>>> model = ASRNDQN("MlpPolicy", "CartPole-v1", asrn=ASRNConfig(calibration=500, refit="periodic",
...                 period=5000))  # doctest: +SKIP
>>> model.learn(50_000, callback=RebootCallback(epsilon=True, alpha_factor=0.5))  # doctest: +SKIP
"""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from asrn._validate import check_real
from asrn.learners.reboot import reboot_count


class RestartedSchedule:
    """``schedule`` read as if training had started at progress ``start`` (1 = the beginning)."""

    def __init__(self, schedule: Any, start: float):
        self.schedule = getattr(schedule, "schedule", schedule)  # restart the original, not a restart
        self.start = float(start)

    def __call__(self, progress_remaining: float) -> float:
        return self.schedule(min(1.0, progress_remaining + 1.0 - self.start))


class ScaledSchedule:
    """``schedule`` times ``scale``."""

    def __init__(self, schedule: Any, scale: float):
        self.schedule = getattr(schedule, "schedule", schedule)
        self.scale = float(scale)

    def __call__(self, progress_remaining: float) -> float:
        return self.scale * self.schedule(progress_remaining)


class RebootCallback(BaseCallback):
    """At each reboot of the model's periodic ASRN: restart DQN's exploration schedule and/or scale
    the learning rate by ``alpha_factor`` (the follow-up paper's ``rasrn-eps`` and ``rasrn-eps-alpha``).

    Attributes:
        reboots: the reboots acted on so far.
        reboot_steps: the model's ``num_timesteps`` at which each was acted on.
    """

    def __init__(self, epsilon: bool = True, alpha_factor: float = 1.0, verbose: int = 0):
        super().__init__(verbose)
        self.epsilon = bool(epsilon)
        self.alpha_factor = check_real("alpha_factor", alpha_factor, low=0.0, high=1.0, low_open=True)
        self.reboots = 0
        self.reboot_steps: list[int] = []

    def _init_callback(self) -> None:
        scheme = getattr(self.model, "asrn_scheme", None)
        if scheme is None or scheme.config.refit != "periodic":
            raise ValueError("RebootCallback needs an ASRN model whose scheme has refit='periodic'")
        if self.epsilon and not hasattr(self.model, "exploration_schedule"):
            raise ValueError(f"epsilon=True needs an exploration schedule ({type(self.model).__name__} has none)")
        self.reboots = reboot_count(scheme)

    def _on_step(self) -> bool:
        due = reboot_count(self.model.asrn_scheme)
        while self.reboots < due:
            self.reboots += 1
            self.reboot_steps.append(int(self.model.num_timesteps))
            progress = float(self.model._current_progress_remaining)
            if self.epsilon:
                self.model.exploration_schedule = RestartedSchedule(self.model.exploration_schedule, progress)
            if self.alpha_factor != 1.0:
                scale = getattr(self.model.lr_schedule, "scale", 1.0) * self.alpha_factor
                self.model.lr_schedule = ScaledSchedule(self.model.lr_schedule, scale)
            if self.verbose:
                print(f"ASRN reboot {self.reboots} at step {self.model.num_timesteps}")
        return True
