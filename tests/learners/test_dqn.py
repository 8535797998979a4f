"""ASRNDQN: hand-computed TD errors and noised targets, equality with SB3's DQN, save/load, refusals."""

from __future__ import annotations

import copy
import csv
import json
import zipfile

import numpy as np
import pytest

th = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from stable_baselines3 import DQN  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402
from stable_baselines3.common.logger import configure  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

from asrn.envs.deep_bandit import DeepBanditEnv  # noqa: E402
from asrn.learners.dqn import ASRNDQN  # noqa: E402
from asrn.scheme import ASRNConfig  # noqa: E402
from sb3_support import linear_model_kwargs, one_torch_thread, replay_fixed_batch, same, weights  # noqa: E402, F401

pytestmark = pytest.mark.deep

SMALL = dict(
    learning_starts=50,
    batch_size=8,
    buffer_size=500,
    train_freq=1,
    target_update_interval=20,
    policy_kwargs=dict(net_arch=[8]),
    device="cpu",
)


def _env(n_envs: int = 1):
    return DummyVecEnv([lambda: DeepBanditEnv(n_features=3, episode_length=20) for _ in range(n_envs)])


# --------------------------------------------------------------------------------------------
# One training step, by hand
# --------------------------------------------------------------------------------------------

# A linear Q-network on 2 features: Q(s) = W s + b, and a different linear target network.
W_ONLINE, B_ONLINE = [[1.0, 0.0], [0.0, 2.0]], [0.0, 0.5]
W_TARGET, B_TARGET = [[0.5, 0.5], [1.0, -1.0]], [0.0, 0.0]
OBS = [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [0.5, 0.5]]
ACTIONS = [0, 1, 1, 0]
REWARDS = [0.0, 3.0, -5.0, 0.0]
NEXT_OBS = [[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]]
DONES = [0.0, 0.0, 1.0, 0.0]
GAMMA = 0.5
# Worked out by hand. Q(s,a) = [1, 2.5, 2.5, 0.5]; max_a' Q_target(s') = [0.5, 1, 1, 0];
# y = r + gamma (1 - done) max = [0.25, 3.5, -5, 0]; v = |y - Q(s,a)|:
V_HAND = [0.75, 1.0, 7.5, 0.5]
# Huber (smooth L1, beta 1) of those errors: 0.28125, 0.5, 7, 0.125; mean:
LOSS_HAND = 1.9765625
# Quantile fit on these 4 pairs with 2 bins: sorted v .5, .75 | 1, 7.5 -> edges [0.5, 1.0];
# rewards 0, 0 | 3, -5 -> S = [0, 4]; N = sqrt(4^2 - S^2) = [4, 0].
EDGES_HAND, S_HAND, N_HAND = [0.5, 1.0], [0.0, 4.0], [4.0, 0.0]


def _linear_model(asrn: ASRNConfig | None, noise_timing: str = "replay") -> ASRNDQN:
    model = ASRNDQN(
        "MlpPolicy",
        DummyVecEnv([lambda: DeepBanditEnv(n_features=2)]),
        asrn=asrn,
        noise_timing=noise_timing,
        gamma=GAMMA,
        **linear_model_kwargs(),
    )
    with th.no_grad():
        for net, (w, b) in ((model.q_net, (W_ONLINE, B_ONLINE)), (model.q_net_target, (W_TARGET, B_TARGET))):
            layer = net.q_net[0]
            layer.weight.copy_(th.tensor(w))
            layer.bias.copy_(th.tensor(b))
    replay_fixed_batch(model, OBS, ACTIONS, REWARDS, NEXT_OBS, DONES)
    return model


def _q_numpy(model, obs) -> np.ndarray:
    layer = model.q_net.q_net[0]
    return np.asarray(obs) @ layer.weight.detach().numpy().T + layer.bias.detach().numpy()


def test_td_errors_and_calibration_by_hand():
    model = _linear_model(ASRNConfig(calibration=4, n_bins=2))
    model.train(gradient_steps=1, batch_size=4)
    td = model.last_td
    np.testing.assert_allclose(td.v, V_HAND, rtol=1e-6)
    # Still calibrating during this step: the target used the raw rewards.
    np.testing.assert_array_equal(td.rewards_used, REWARDS)
    np.testing.assert_allclose(td.td_used, V_HAND, rtol=1e-6)
    assert model.logger.name_to_value["train/loss"] == pytest.approx(LOSS_HAND, rel=1e-6)
    scheme = model.asrn_scheme
    # K = 4 rewards recorded; the fit happens at the next reward, in the next step.
    assert scheme.seen == 4 and not scheme.calibrated
    model.train(gradient_steps=1, batch_size=4)
    assert scheme.calibrated and scheme.noised == 3
    np.testing.assert_allclose(scheme.edges, EDGES_HAND)
    np.testing.assert_allclose(scheme.S, S_HAND)
    np.testing.assert_allclose(scheme.N, N_HAND)


def test_noised_targets_by_hand():
    model = _linear_model(ASRNConfig(calibration=4, n_bins=2))
    model.train(gradient_steps=1, batch_size=4)  # calibrates
    rng = copy.deepcopy(model.asrn_scheme.rng)
    assert not model.asrn_scheme.calibrated
    # Step 2: TD errors under the networks as they are now (the online net moved in step 1).
    q = _q_numpy(model, OBS)[np.arange(4), ACTIONS]
    next_max = _q_numpy_target(model, NEXT_OBS).max(axis=1)
    bootstrap = (1 - np.array(DONES)) * GAMMA * next_max
    v = np.abs(np.array(REWARDS) + bootstrap - q)
    bins = np.where(v >= EDGES_HAND[1], 1, 0)  # the largest b with edge_b <= v, else 0
    # The first reward of this step is the one at which the fit happens: it passes unchanged.
    r_used = np.array(REWARDS, dtype=np.float64)
    r_used[1:] += np.array(N_HAND)[bins[1:]] * rng.standard_normal(3)
    y_used = r_used + bootstrap
    model.train(gradient_steps=1, batch_size=4)
    td = model.last_td
    np.testing.assert_allclose(td.v, v, rtol=1e-5)
    np.testing.assert_allclose(td.rewards_used, r_used, rtol=1e-6)
    np.testing.assert_allclose(td.td_used, np.abs(y_used - q), rtol=1e-5, atol=1e-6)
    err = np.abs(y_used - q)
    huber = np.where(err < 1, 0.5 * err**2, err - 0.5).mean()
    assert model.logger.name_to_value["train/loss"] == pytest.approx(huber, rel=1e-5)
    # Something was noised: the noise is not a no-op.
    assert not np.allclose(r_used, REWARDS)
    model._record_asrn()  # what dump_logs() records
    assert model.logger.name_to_value["asrn/mean_abs_noise"] == pytest.approx(np.abs(r_used - REWARDS).sum() / 3)


def _q_numpy_target(model, obs) -> np.ndarray:
    layer = model.q_net_target.q_net[0]
    return np.asarray(obs) @ layer.weight.detach().numpy().T + layer.bias.detach().numpy()


# --------------------------------------------------------------------------------------------
# Equality with SB3's DQN
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("n_envs", [1, 2])
def test_asrn_off_gives_sb3_weights_exactly(n_envs):
    steps = 150
    plain = DQN("MlpPolicy", _env(n_envs), seed=7, **SMALL).learn(steps)
    off = ASRNDQN("MlpPolicy", _env(n_envs), seed=7, **SMALL).learn(steps)
    # ASRNDQN's own update loop (taken whenever it records or noises) changes nothing either.
    recording = ASRNDQN("MlpPolicy", _env(n_envs), seed=7, record_td=True, **SMALL).learn(steps)
    calibrating = ASRNDQN("MlpPolicy", _env(n_envs), seed=7, asrn=ASRNConfig(calibration=10**7), **SMALL).learn(steps)
    assert same(weights(plain), weights(off))
    assert same(weights(plain), weights(recording)) and recording.last_td is not None
    assert same(weights(plain), weights(calibrating))
    # And the comparison can fail: with ASRN calibrated early, the weights differ.
    on = ASRNDQN("MlpPolicy", _env(n_envs), seed=7, asrn=ASRNConfig(calibration=80), **SMALL).learn(steps)
    assert on.asrn_scheme.calibrated
    assert not same(weights(plain), weights(on))


def test_same_seed_same_weights_with_asrn():
    a = ASRNDQN("MlpPolicy", _env(), seed=3, asrn=ASRNConfig(calibration=80), **SMALL).learn(150)
    b = ASRNDQN("MlpPolicy", _env(), seed=3, asrn=ASRNConfig(calibration=80), **SMALL).learn(150)
    assert same(weights(a), weights(b))
    assert a.asrn_scheme.state_dict() == b.asrn_scheme.state_dict()


# --------------------------------------------------------------------------------------------
# Save / load
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("calibration", [80, 10**6])  # fitted, and mid-calibration
def test_save_load_round_trip(tmp_path, calibration):
    model = ASRNDQN("MlpPolicy", _env(), seed=1, asrn=ASRNConfig(calibration=calibration), **SMALL).learn(120)
    path = tmp_path / "model.zip"
    model.save(path)
    # The scheme is stored as plain JSON inside SB3's zip, not pickled.
    with zipfile.ZipFile(path) as zf:
        data = json.loads(zf.read("data"))
    assert data["_asrn_state"]["format"] == "asrn-state"
    assert "asrn_scheme" not in data and "asrn_config" not in data
    loaded = ASRNDQN.load(path, env=_env(), device="cpu")
    assert loaded.asrn_scheme.state_dict() == model.asrn_scheme.state_dict()
    assert loaded.asrn_config == model.asrn_config
    assert same(weights(loaded), weights(model))
    # Training continues from the saved scheme (counters keep growing; a frozen fit stays).
    seen = loaded.asrn_scheme.seen
    fit_before = None if not loaded.asrn_scheme.calibrated else loaded.asrn_scheme.fitted.to_dict()
    loaded.learn(60, reset_num_timesteps=False)
    assert loaded.asrn_scheme.seen == seen + 60 * SMALL["batch_size"]
    if fit_before is not None:
        assert loaded.asrn_scheme.fitted.to_dict() == fit_before


def test_loaded_model_draws_the_same_noise(tmp_path):
    model = _linear_model(ASRNConfig(calibration=4, n_bins=2))
    model.train(1, 4)
    model.save(tmp_path / "m.zip")
    loaded = ASRNDQN.load(tmp_path / "m.zip", device="cpu")
    loaded.replay_buffer = model.replay_buffer
    loaded.set_logger(configure(folder=None, format_strings=[]))
    model.train(1, 4)
    loaded.train(1, 4)
    np.testing.assert_array_equal(model.last_td.rewards_used, loaded.last_td.rewards_used)
    assert same(weights(model), weights(loaded))


# --------------------------------------------------------------------------------------------
# Store-time noise, vectorised envs, n-step, VecNormalize, logger and callbacks
# --------------------------------------------------------------------------------------------


def test_store_timing_noises_the_buffer_once():
    model = ASRNDQN("MlpPolicy", _env(2), seed=2, asrn=ASRNConfig(calibration=40), noise_timing="store", **SMALL).learn(
        200
    )
    scheme = model.asrn_scheme
    # Transitions are scored once learning has started: 200 - 50 of the 200 (counted over both envs).
    assert scheme.seen == 200 - SMALL["learning_starts"]
    assert scheme.calibrated
    buf = model.replay_buffer
    n = buf.pos
    boring = buf.actions[:n, :, 0] == 0
    rewards = buf.rewards[:n]
    # Boring rewards are exactly 0 in the environment; stored after calibration, they are noised
    # wherever their bin has N_b > 0.
    early = np.arange(n)[:, None] < SMALL["learning_starts"] // 2  # buffer rows are steps of both envs
    assert np.all(rewards[boring & early] == 0)
    assert np.any(rewards[boring & ~early] != 0)


def test_refusals():
    with pytest.raises(ValueError, match="noise_timing"):
        ASRNDQN("MlpPolicy", _env(), asrn=ASRNConfig(calibration=20), noise_timing="later", **SMALL)
    with pytest.raises(ValueError, match="n_steps=1"):
        ASRNDQN("MlpPolicy", _env(), asrn=ASRNConfig(calibration=20), noise_timing="store", n_steps=3, **SMALL)
    with pytest.raises(ValueError, match="VecNormalize"):
        ASRNDQN("MlpPolicy", VecNormalize(_env()), asrn=ASRNConfig(calibration=20), noise_timing="store", **SMALL)
    with pytest.raises(ValueError, match="ASRNConfig"):
        ASRNDQN("MlpPolicy", _env(), asrn={"calibration": 20}, **SMALL)


def test_replay_timing_with_n_steps_and_vecnormalize():
    nstep = ASRNDQN("MlpPolicy", _env(), seed=0, asrn=ASRNConfig(calibration=80), n_steps=3, **SMALL).learn(150)
    assert nstep.asrn_scheme.calibrated
    norm = ASRNDQN("MlpPolicy", VecNormalize(_env()), seed=0, asrn=ASRNConfig(calibration=80), **SMALL).learn(150)
    assert norm.asrn_scheme.calibrated


def test_logger_and_callbacks(tmp_path):
    calls = []

    class Count(BaseCallback):
        def _on_step(self) -> bool:
            calls.append(self.model.asrn_scheme.calibrated)
            return True

    model = ASRNDQN("MlpPolicy", _env(), seed=0, asrn=ASRNConfig(calibration=80, n_bins=4), **SMALL)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(200, callback=Count(), log_interval=1)  # episodes of 20 steps: a dump every 20
    assert len(calls) == 200 and not calls[0] and calls[-1]
    with open(tmp_path / "progress.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    columns = set(rows[0])
    assert {"asrn/calibrated", "asrn/mean_abs_noise", "train/loss"} <= columns
    for b in range(4):
        assert {f"asrn/edge_{b}", f"asrn/S_{b}", f"asrn/N_{b}"} <= columns
    assert rows[0]["asrn/calibrated"] == "0" and rows[-1]["asrn/calibrated"] == "1"
    assert float(rows[-1]["asrn/N_0"]) == pytest.approx(float(model.asrn_scheme.N[0]))
    assert float(rows[-1]["asrn/mean_abs_noise"]) >= 0
