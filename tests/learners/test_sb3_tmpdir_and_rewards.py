"""The SB3 learners: no folder left in $TMPDIR by SB3's default logger, and a reward that is not a
finite number refused where it arrives, naming it and the step, for every learner."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

th = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

import asrn.learners as learners  # noqa: E402
from asrn.envs.deep_bandit import ContinuousDeepBanditEnv, DeepBanditEnv  # noqa: E402
from asrn.scheme import ASRNConfig  # noqa: E402

pytestmark = pytest.mark.deep

ALGOS = ["dqn", "ppo", "a2c", "sac", "td3"]
SETTINGS = {
    "dqn": dict(learning_starts=8, batch_size=4, buffer_size=100, train_freq=1),
    "ppo": dict(n_steps=16, batch_size=8, n_epochs=1),
    "a2c": dict(n_steps=8),
    "sac": dict(learning_starts=8, batch_size=4, buffer_size=100),
    "td3": dict(learning_starts=8, batch_size=4, buffer_size=100),
}


class _BadReward(gym.Wrapper):
    """Pays ``value`` instead of the reward at the ``at``-th step (counted from 1)."""

    def __init__(self, env, at: int, value: float):
        super().__init__(env)
        self.at, self.value, self.count = at, value, 0

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.count += 1
        return obs, (self.value if self.count == self.at else reward), terminated, truncated, info


def _model(algo: str, env_wrap=None, **extra):
    env_cls = ContinuousDeepBanditEnv if algo in ("sac", "td3") else DeepBanditEnv

    def make():
        env = env_cls(n_features=3, episode_length=10)
        return env_wrap(env) if env_wrap else env

    cls = getattr(learners, f"ASRN{algo.upper()}")
    kwargs = dict(policy_kwargs=dict(net_arch=[4]), device="cpu", seed=0, **SETTINGS[algo])
    return cls("MlpPolicy", DummyVecEnv([make]), **kwargs, **extra)


@pytest.fixture
def tmpdir_env(tmp_path, monkeypatch):
    """A $TMPDIR of the test's own, so that what SB3 leaves there can be seen."""
    import tempfile

    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setenv("TMPDIR", str(folder))
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    monkeypatch.setattr(tempfile, "tempdir", None)  # read $TMPDIR again
    return folder


def _sb3_folders(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("SB3-"))


@pytest.mark.parametrize(("algo", "verbose"), [*((a, 0) for a in ALGOS), ("dqn", 1), ("ppo", 1)])
def test_learning_leaves_no_folder_in_tmpdir(tmpdir_env, algo, verbose, capsys):
    model = _model(algo, asrn=ASRNConfig(calibration=8, n_bins=2), verbose=verbose)
    model.learn(32, log_interval=1)
    model.learn(16, reset_num_timesteps=False)
    assert _sb3_folders(tmpdir_env) == []
    if verbose:  # the console table is kept
        assert "total_timesteps" in capsys.readouterr().out


def test_a_logger_the_user_set_is_kept(tmpdir_env, tmp_path):
    from stable_baselines3.common.logger import configure

    model = _model("dqn")
    model.set_logger(configure(str(tmp_path / "csv"), ["csv"]))
    model.learn(32, log_interval=1)
    assert (tmp_path / "csv" / "progress.csv").stat().st_size > 0


def test_the_deep_experiments_control_qrdqn_leaves_no_folder_either(tmpdir_env):
    pytest.importorskip("sb3_contrib")
    from asrn.experiments.consultant import ConsultantConfig
    from asrn.experiments.consultant.run import build_model

    build_model(ConsultantConfig(smoke=True, steps=64), "qrdqn", 0).learn(64)
    assert _sb3_folders(tmpdir_env) == []


@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize(("value", "with_asrn"), [(float("inf"), True), (float("nan"), False), (-float("inf"), True)])
def test_a_reward_that_is_not_finite_is_refused_at_its_step(algo, value, with_asrn):
    asrn = ASRNConfig(calibration=8, n_bins=2) if with_asrn else None
    model = _model(algo, env_wrap=lambda env: _BadReward(env, at=21, value=value), asrn=asrn)
    with pytest.raises(ValueError, match=rf"reward {value} .*step 21\b.*not a finite number"):
        model.learn(48)


def test_finite_rewards_learn_as_before():
    # The check reads the rewards only: a run of finite rewards is the same run, bit for bit.
    from stable_baselines3 import PPO

    ours = _model("ppo").learn(32)
    env = DummyVecEnv([lambda: DeepBanditEnv(n_features=3, episode_length=10)])
    theirs = PPO("MlpPolicy", env, policy_kwargs=dict(net_arch=[4]), device="cpu", seed=0, **SETTINGS["ppo"])
    theirs.learn(32)
    for a, b in zip(ours.policy.state_dict().values(), theirs.policy.state_dict().values(), strict=True):
        assert th.equal(a, b)
    assert np.isfinite(ours.rollout_buffer.rewards).all()
