"""The SB3 reboot hook: DQN's exploration schedule restarted and its learning rate scaled at each
reboot of its periodic ASRN (:class:`asrn.learners.sb3_reboot.RebootCallback`)."""

from __future__ import annotations

import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402

from asrn.learners.dqn import ASRNDQN  # noqa: E402
from asrn.learners.reboot import reboot_count  # noqa: E402
from asrn.learners.sb3_reboot import RebootCallback, RestartedSchedule, ScaledSchedule  # noqa: E402
from asrn.scheme import ASRNConfig  # noqa: E402
from sb3_support import one_torch_thread  # noqa: E402,F401


class _Rates(BaseCallback):
    """The exploration rate and learning-rate schedule's value after each step."""

    def __init__(self):
        super().__init__()
        self.eps, self.lr = [], []

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        self.eps.append(self.model.exploration_rate)
        self.lr.append(self.model.lr_schedule(self.model._current_progress_remaining))


def _model(**asrn):
    scheme = ASRNConfig(calibration=20, n_bins=2, refit="periodic", period=60, **asrn)
    return ASRNDQN(
        "MlpPolicy",
        "CartPole-v1",
        asrn=scheme,
        learning_starts=10,
        batch_size=4,
        train_freq=1,
        exploration_fraction=0.5,
        learning_rate=1e-3,
        policy_kwargs=dict(net_arch=[8]),
        seed=0,
        device="cpu",
    )


def test_exploration_restarts_and_the_learning_rate_halves_at_each_reboot():
    model = _model()
    hook, rates = RebootCallback(epsilon=True, alpha_factor=0.5), _Rates()
    model.learn(200, callback=[hook, rates])
    n = reboot_count(model.asrn_scheme)
    # 4 learned rewards per gradient step, a reboot every 60: about one every 15 steps.
    assert n >= 8 and hook.reboots == n and len(hook.reboot_steps) == n
    assert model.lr_schedule(0.5) == pytest.approx(1e-3 * 0.5**n)
    assert model.policy.optimizer.param_groups[0]["lr"] <= 1e-3 * 0.5 ** (n - 1) * (1 + 1e-9)
    # Right after a reboot the exploration rate is back at its start (1.0, less one step of decay);
    # without the hook it would be at its end value (0.05) after step 100.
    late = [s for s in hook.reboot_steps if s > 110]
    assert late
    for s in late:
        assert rates.eps[s - 1] > 0.9, (s, rates.eps[s - 2 : s + 1])


def test_without_the_hook_nothing_restarts_and_bad_use_is_refused():
    model = _model()
    rates = _Rates()
    model.learn(150, callback=rates)
    assert rates.eps[-1] == pytest.approx(0.05) and rates.lr[-1] == pytest.approx(1e-3)
    frozen = ASRNDQN("MlpPolicy", "CartPole-v1", asrn=ASRNConfig(calibration=20, n_bins=2), learning_starts=10)
    with pytest.raises(ValueError, match="periodic"):
        frozen.learn(20, callback=RebootCallback())
    with pytest.raises(ValueError, match="alpha_factor"):
        RebootCallback(alpha_factor=2.0)


def test_the_schedules_by_hand():
    def lin(p):
        return 0.1 + 0.9 * p

    restarted = RestartedSchedule(lin, 0.6)
    assert restarted(0.6) == lin(1.0) and restarted(0.5) == pytest.approx(lin(0.9))
    assert RestartedSchedule(restarted, 0.2).schedule is lin  # a restart restarts the original
    scaled = ScaledSchedule(ScaledSchedule(lin, 0.5), 0.25)
    assert scaled.schedule is lin and scaled(1.0) == 0.25
