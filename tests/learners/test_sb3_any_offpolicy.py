"""ASRN beyond the five SB3 classes: sb3-contrib's QR-DQN (its own class), any other off-policy
algorithm (asrn_off_policy: TQC, CrossQ, DDPG, a class of one's own), and the early-fit warning."""

from __future__ import annotations

import copy
import warnings

import numpy as np
import pytest

th = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")
sb3_contrib = pytest.importorskip("sb3_contrib")

from sb3_contrib import QRDQN, TQC, CrossQ  # noqa: E402
from sb3_contrib.common.utils import quantile_huber_loss  # noqa: E402
from stable_baselines3 import DDPG, DQN, PPO, SAC  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

from asrn.envs.deep_bandit import ContinuousDeepBanditEnv, DeepBanditEnv  # noqa: E402
from asrn.learners import (  # noqa: E402
    ASRNA2C,
    ASRNDQN,
    ASRNPPO,
    ASRNQRDQN,
    ASRNTD3,
    EarlyFitWarning,
    asrn_off_policy,
    calibration_for,
)
from asrn.learners.calibration import EARLY_FIT_GRADIENT_STEPS  # noqa: E402
from asrn.scheme import ASRNConfig, fit  # noqa: E402
from sb3_support import linear_model_kwargs, one_torch_thread, replay_fixed_batch, same, weights  # noqa: E402, F401

pytestmark = pytest.mark.deep

STEPS = 100
NEVER = ASRNConfig(calibration=10**7)  # still calibrating at the end of every run here


def _env(continuous: bool = False, n_envs: int = 1):
    env_cls = ContinuousDeepBanditEnv if continuous else DeepBanditEnv
    return DummyVecEnv([lambda: env_cls(n_features=3, episode_length=10) for _ in range(n_envs)])


def _qrdqn_kwargs(**extra):
    base = dict(learning_starts=30, batch_size=8, buffer_size=500, train_freq=1, target_update_interval=20)
    return dict(base, policy_kwargs=dict(net_arch=[8], n_quantiles=5), device="cpu", seed=3, **extra)


def _quiet(cls, *args, **kwargs):
    """A model built without the early-fit warning these tiny runs trigger on purpose."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EarlyFitWarning)
        return cls(*args, **kwargs)


# --------------------------------------------------------------------------------------------
# QR-DQN
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("n_envs", [1, 2])
def test_qrdqn_learns_as_sb3_contrib_until_it_noises(n_envs):
    plain = QRDQN("MlpPolicy", _env(n_envs=n_envs), **_qrdqn_kwargs()).learn(STEPS)
    for name, extra in {
        "off": {},
        "recording": dict(record_td=True),
        "calibrating": dict(asrn=NEVER),
        "store, calibrating": dict(asrn=NEVER, noise_timing="store"),
    }.items():
        model = ASRNQRDQN("MlpPolicy", _env(n_envs=n_envs), **_qrdqn_kwargs(**extra)).learn(STEPS)
        assert same(weights(plain), weights(model)), name
    on = _quiet(ASRNQRDQN, "MlpPolicy", _env(n_envs=n_envs), **_qrdqn_kwargs(asrn=ASRNConfig(calibration=80, n_bins=2)))
    on.learn(STEPS)
    assert on.asrn_scheme.calibrated and on.asrn_scheme.noised > 0
    assert not same(weights(plain), weights(on))


GAMMA = 0.5
OBS = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [0.5, -0.5]])
ACTIONS = np.array([0, 1, 1, 0])
REWARDS = np.array([0.0, 3.0, -5.0, 0.0])
NEXT_OBS = np.array([[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]])
DONES = np.array([0.0, 0.0, 1.0, 0.0])
N_QUANTILES = 3


def _linear_qrdqn(asrn: ASRNConfig) -> ASRNQRDQN:
    kwargs = dict(linear_model_kwargs(), learning_rate=0.1)  # the nets move between the two steps
    kwargs["policy_kwargs"]["n_quantiles"] = N_QUANTILES
    model = _quiet(
        ASRNQRDQN, "MlpPolicy", DummyVecEnv([lambda: DeepBanditEnv(n_features=2)]), asrn=asrn, gamma=GAMMA, **kwargs
    )
    rng = np.random.default_rng(5)
    with th.no_grad():
        for net in (model.quantile_net, model.quantile_net_target):
            layer = net.quantile_net[0]  # obs -> quantiles x actions, linear
            layer.weight.copy_(th.tensor(rng.normal(size=layer.weight.shape), dtype=th.float32))
            layer.bias.copy_(th.tensor(rng.normal(size=layer.bias.shape), dtype=th.float32))
    replay_fixed_batch(model, OBS, ACTIONS, REWARDS, NEXT_OBS, DONES)
    return model


def _quantiles(net, obs: np.ndarray) -> np.ndarray:
    layer = net.quantile_net[0]
    out = obs @ layer.weight.detach().numpy().T + layer.bias.detach().numpy()
    return out.reshape(len(obs), N_QUANTILES, 2)  # (sample, quantile, action), as QuantileNetwork views it


def _qrdqn_by_hand(model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The coming step's current quantiles of the taken actions, target quantiles and ``v``."""
    current = _quantiles(model.quantile_net, OBS)[np.arange(4), :, ACTIONS]
    following = _quantiles(model.quantile_net_target, NEXT_OBS)
    greedy = following.mean(axis=1).argmax(axis=1)
    target = REWARDS[:, None] + GAMMA * (1 - DONES[:, None]) * following[np.arange(4), :, greedy]
    return current, target, np.abs(target.mean(axis=1) - current.mean(axis=1))


def _loss(current: np.ndarray, target: np.ndarray) -> float:
    as_tensor = lambda a: th.tensor(a, dtype=th.float32)  # noqa: E731
    return float(quantile_huber_loss(as_tensor(current), as_tensor(target), sum_over_quantiles=True))


def test_qrdqn_v_and_noised_target_quantiles_by_hand():
    model = _linear_qrdqn(ASRNConfig(calibration=4, n_bins=2))
    current, target, v = _qrdqn_by_hand(model)
    model.train(gradient_steps=1, batch_size=4)  # calibration: the 4 pairs are recorded
    td = model.last_td
    np.testing.assert_allclose(td.v, v, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(td.rewards_used, REWARDS)
    assert model.logger.name_to_value["train/loss"] == pytest.approx(_loss(current, target), rel=1e-5)
    expected = fit(td.v, REWARDS, n_bins=2)
    assert expected.N.max() > 0

    # Step 2, under the nets as they are now: the first reward is the fit's and passes unchanged.
    current, target, v = _qrdqn_by_hand(model)
    rng = copy.deepcopy(model.asrn_scheme.rng)
    model.train(gradient_steps=1, batch_size=4)
    np.testing.assert_allclose(model.asrn_scheme.N, expected.N)
    td = model.last_td
    np.testing.assert_allclose(td.v, v, rtol=1e-5, atol=1e-6)
    noise = np.zeros(4)  # binned by the learner's own v (a hand v a rounding away from an edge may bin apart)
    noise[1:] = expected.noise_std(td.v[1:]) * rng.standard_normal(3)
    np.testing.assert_allclose(td.rewards_used, REWARDS + noise, rtol=1e-6)
    # Every target quantile moves by its sample's noise.
    assert model.logger.name_to_value["train/loss"] == pytest.approx(_loss(current, target + noise[:, None]), rel=1e-4)
    assert not np.allclose(noise, 0.0)


def test_qrdqn_store_timing_and_save_load(tmp_path):
    model = _quiet(ASRNQRDQN, "MlpPolicy", _env(), **_qrdqn_kwargs(asrn=ASRNConfig(calibration=20, n_bins=2)),
                   noise_timing="store")  # fmt: skip
    model.learn(STEPS)
    assert model.asrn_scheme.seen == STEPS - 30 and model.asrn_scheme.noised > 0
    n = model.replay_buffer.pos
    boring = model.replay_buffer.actions[:n, 0, 0] == 0
    assert np.any(model.replay_buffer.rewards[:n, 0][boring] != 0)  # the boring choice pays 0: noise was stored
    model.save(tmp_path / "m.zip")
    loaded = ASRNQRDQN.load(tmp_path / "m.zip", env=_env(), device="cpu")
    assert loaded.asrn_scheme.state_dict() == model.asrn_scheme.state_dict() and loaded.noise_timing == "store"


# --------------------------------------------------------------------------------------------
# asrn_off_policy: any off-policy algorithm
# --------------------------------------------------------------------------------------------


def test_asrn_off_policy_gives_the_dedicated_class_where_there_is_one():
    assert asrn_off_policy(DQN) is ASRNDQN and asrn_off_policy(QRDQN) is ASRNQRDQN
    ddpg = asrn_off_policy(DDPG)  # DDPG keeps TD3's gradient step: the dedicated copy of it applies
    assert issubclass(ddpg, ASRNTD3) and issubclass(ddpg, DDPG) and ddpg.__name__ == "ASRNDDPG"
    assert asrn_off_policy(DDPG) is ddpg and asrn_off_policy(TQC) is asrn_off_policy(TQC)
    assert "asrn" in __import__("inspect").signature(asrn_off_policy(TQC)).parameters


@pytest.mark.parametrize(
    ("algorithm", "kwargs"),
    [
        (TQC, dict(policy_kwargs=dict(net_arch=[8], n_quantiles=5))),
        (CrossQ, dict(policy_kwargs=dict(net_arch=[8]))),
        (DDPG, dict(policy_kwargs=dict(net_arch=[8]))),
    ],
    ids=["tqc", "crossq", "ddpg"],
)
def test_any_algorithm_learns_as_its_parent_until_it_noises(algorithm, kwargs):
    cls = asrn_off_policy(algorithm)
    common = dict(learning_starts=30, batch_size=8, buffer_size=500, device="cpu", seed=3)
    plain = algorithm("MlpPolicy", _env(True), **common, **copy.deepcopy(kwargs)).learn(80)
    for name, extra in {
        "off": {},
        "calibrating": dict(asrn=NEVER),
        "store": dict(asrn=NEVER, noise_timing="store"),
    }.items():
        model = cls("MlpPolicy", _env(True), **common, **copy.deepcopy(kwargs), **extra).learn(80)
        assert same(weights(plain), weights(model)), name
    on = _quiet(
        cls, "MlpPolicy", _env(True), **common, **copy.deepcopy(kwargs), asrn=ASRNConfig(calibration=80, n_bins=2)
    )
    on.learn(120)
    assert on.asrn_scheme.calibrated and on.asrn_scheme.noised > 0
    assert on.asrn_scheme.N[0] > 0 and on.asrn_scheme.N[-1] == 0  # the boring choice's bins get the noise


class _OwnDQN(DQN):
    """A DQN with a gradient step of its own: no dedicated copy applies, the batch is noised."""

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        super().train(gradient_steps, batch_size)


def _linear_own_dqn(cls, asrn: ASRNConfig):
    model = _quiet(cls, "MlpPolicy", DummyVecEnv([lambda: DeepBanditEnv(n_features=2)]), asrn=asrn, gamma=GAMMA,
                   **linear_model_kwargs())  # fmt: skip
    rng = np.random.default_rng(7)
    with th.no_grad():
        for net in (model.q_net, model.q_net_target):
            layer = net.q_net[0]
            layer.weight.copy_(th.tensor(rng.normal(size=layer.weight.shape), dtype=th.float32))
            layer.bias.copy_(th.tensor(rng.normal(size=layer.bias.shape), dtype=th.float32))
    replay_fixed_batch(model, OBS, ACTIONS, REWARDS, NEXT_OBS, DONES)
    return model


def _dqn_by_hand(model) -> tuple[np.ndarray, np.ndarray]:
    def q(net, obs):
        layer = net.q_net[0]
        return obs @ layer.weight.detach().numpy().T + layer.bias.detach().numpy()

    current = q(model.q_net, OBS)[np.arange(4), ACTIONS]
    y = REWARDS + GAMMA * (1 - DONES) * q(model.q_net_target, NEXT_OBS).max(axis=1)
    return current, y


def _smooth_l1(current: np.ndarray, y: np.ndarray) -> float:
    d = np.abs(current - y)
    return float(np.mean(np.where(d < 1, 0.5 * d**2, d - 0.5)))


def test_a_noised_batch_by_hand_and_the_batch_sampler_given_back():
    cls = asrn_off_policy(_OwnDQN)
    assert not issubclass(cls, ASRNDQN)
    model = _linear_own_dqn(cls, ASRNConfig(calibration=4, n_bins=2))
    own_sampler = model.replay_buffer.sample
    current, y = _dqn_by_hand(model)
    model.train(gradient_steps=1, batch_size=4)
    np.testing.assert_allclose(model.last_td.v, np.abs(y - current), rtol=1e-5, atol=1e-6)
    assert model.logger.name_to_value["train/loss"] == pytest.approx(_smooth_l1(current, y), rel=1e-5)
    expected = fit(model.last_td.v, REWARDS, n_bins=2)
    assert expected.N.max() > 0
    current, y = _dqn_by_hand(model)
    rng = copy.deepcopy(model.asrn_scheme.rng)
    model.train(gradient_steps=1, batch_size=4)
    np.testing.assert_allclose(model.last_td.v, np.abs(y - current), rtol=1e-5, atol=1e-6)
    noise = np.zeros(4)
    noise[1:] = expected.noise_std(model.last_td.v[1:]) * rng.standard_normal(3)
    np.testing.assert_allclose(model.last_td.rewards_used, REWARDS + noise, rtol=1e-6)
    assert model.logger.name_to_value["train/loss"] == pytest.approx(_smooth_l1(current, y + noise), rel=1e-4)
    assert not np.allclose(noise, 0.0)
    assert model.replay_buffer.sample is own_sampler  # the buffer's sampler is its own again after train()


def test_own_value_functions_are_used():
    calls = []

    def q1(model, obs, actions):
        calls.append("q1")
        return th.gather(model.q_net(obs), dim=1, index=actions.long())

    def next_value(model, next_obs):
        calls.append("next")
        return th.zeros(len(next_obs), 1)  # a bootstrap of 0: v = |r - Q(s, a)|

    cls = asrn_off_policy(_OwnDQN, q1=q1, next_value=next_value)
    model = _linear_own_dqn(cls, ASRNConfig(calibration=4, n_bins=2))
    current, _ = _dqn_by_hand(model)
    model.train(gradient_steps=1, batch_size=4)
    assert calls == ["q1", "next"]
    np.testing.assert_allclose(model.last_td.v, np.abs(REWARDS - current), rtol=1e-5, atol=1e-6)


def test_asrn_off_policy_refusals():
    with pytest.raises(ValueError, match="off-policy algorithm class"):
        asrn_off_policy(PPO)
    with pytest.raises(ValueError, match="off-policy algorithm class"):
        asrn_off_policy("TQC")
    with pytest.raises(ValueError, match="already has ASRN"):
        asrn_off_policy(ASRNDQN)
    with pytest.raises(ValueError, match="both q1 and next_value"):
        asrn_off_policy(TQC, q1=lambda m, o, a: o)

    class Strange(SAC):
        def _setup_model(self):
            super()._setup_model()
            del self.critic  # no network of a known family

        def train(self, gradient_steps, batch_size=64):  # not SAC's step: no dedicated class
            pass

    with pytest.raises(ValueError, match="give q1.*next_value"):
        asrn_off_policy(Strange)("MlpPolicy", _env(True), device="cpu", asrn=NEVER)


# --------------------------------------------------------------------------------------------
# Calibration in learned transitions; on-policy refusal of noise_timing
# --------------------------------------------------------------------------------------------


def test_an_early_fit_warns_at_the_line_that_builds_the_model():
    with pytest.warns(EarlyFitWarning, match=r"ASRNDQN: ASRN fits after 32 gradient step\(s\).*calibration >= 1600"):
        ASRNDQN("MlpPolicy", _env(), asrn=ASRNConfig(), batch_size=32, device="cpu")  # K = 1000 samples
    with pytest.warns(EarlyFitWarning) as record:
        ASRNDQN("MlpPolicy", _env(), asrn=ASRNConfig(), batch_size=32, device="cpu")
    assert record[0].filename == __file__
    late = 32 * EARLY_FIT_GRADIENT_STEPS - 1  # wait + K + 1 samples: the fit is in gradient step 50
    with warnings.catch_warnings():
        warnings.simplefilter("error", EarlyFitWarning)
        ASRNDQN("MlpPolicy", _env(), asrn=ASRNConfig(calibration=late), batch_size=32, device="cpu")
        ASRNDQN("MlpPolicy", _env(), asrn=ASRNConfig(), noise_timing="store", device="cpu")  # K counts stored steps
        ASRNDQN("MlpPolicy", _env(), device="cpu")
    with pytest.warns(EarlyFitWarning, match="fits after 49 gradient"):
        ASRNDQN("MlpPolicy", _env(), asrn=ASRNConfig(calibration=late - 32), batch_size=32, device="cpu")


def test_calibration_for_counts_learned_transitions():
    # 20000 steps, learning from step 1000, a gradient step every 4: 4750 steps of 32 samples, a tenth.
    assert calibration_for(20_000, batch_size=32, learning_starts=1000, train_freq=4) == 15_200
    assert calibration_for(1000, batch_size=64, gradient_steps=2, n_envs=2, fraction=0.5) == 500 * 2 * 64 // 2
    assert calibration_for(10, batch_size=4, learning_starts=100) == 10  # never below n_bins
    with pytest.raises(ValueError, match="fraction"):
        calibration_for(1000, batch_size=32, fraction=0.0)
    k = calibration_for(6000, batch_size=32, learning_starts=500)
    with warnings.catch_warnings():
        warnings.simplefilter("error", EarlyFitWarning)
        ASRNDQN("MlpPolicy", _env(), asrn=ASRNConfig(calibration=k), batch_size=32, device="cpu")


@pytest.mark.parametrize("cls", [ASRNPPO, ASRNA2C])
def test_on_policy_learners_say_noise_timing_is_not_theirs(cls):
    with pytest.raises(ValueError, match=rf"^{cls.__name__} takes no noise_timing: an on-policy learner noises"):
        cls("MlpPolicy", _env(), noise_timing="store", device="cpu")


def test_the_experiments_rule_of_a_tenth_of_the_run_is_not_warned_of_but_a_chosen_k_is():
    from asrn.experiments.deep import DeepConfig, make_model

    kwargs = dict(batch_size=8, learning_starts=10, buffer_size=100)
    with warnings.catch_warnings():
        warnings.simplefilter("error", EarlyFitWarning)
        make_model(ASRNDQN, "asrn", _env(), DeepConfig(steps=200), seed=0, **kwargs)  # K: a tenth of a tiny run
    with pytest.warns(EarlyFitWarning, match="fits after 3 gradient"):
        make_model(ASRNDQN, "asrn", _env(), DeepConfig(steps=200, calibration=20), seed=0, **kwargs)
