"""ASRNSAC and ASRNTD3: hand-computed v and noised targets on linear critics, equality with SB3's
classes, store-time noise, refusals, vectorised envs and VecNormalize."""

from __future__ import annotations

import copy

import numpy as np
import pytest

th = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from stable_baselines3 import SAC, TD3  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

from asrn.envs.deep_bandit import ContinuousDeepBanditEnv  # noqa: E402
from asrn.learners import ASRNSAC, ASRNTD3  # noqa: E402
from asrn.scheme import ASRNConfig, fit  # noqa: E402
from sb3_support import linear_model_kwargs, one_torch_thread, replay_fixed_batch, same, weights  # noqa: E402, F401

pytestmark = pytest.mark.deep

PAIRS = [(SAC, ASRNSAC), (TD3, ASRNTD3)]
IDS = ["sac", "td3"]


def _small(**extra):
    """Tiny settings (a fresh dict each time: SB3 writes into ``policy_kwargs``)."""
    base = dict(learning_starts=40, batch_size=8, buffer_size=500, policy_kwargs=dict(net_arch=[8]), device="cpu")
    return {**base, **extra}


LEARNING_STARTS = 40


def _env(n_envs: int = 1):
    return DummyVecEnv([lambda: ContinuousDeepBanditEnv(n_features=3, episode_length=20) for _ in range(n_envs)])


# --------------------------------------------------------------------------------------------
# One gradient step, by hand, on linear critics
# --------------------------------------------------------------------------------------------

GAMMA, ALPHA = 0.5, 0.25  # discount; SAC's (fixed) entropy coefficient
OBS = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [0.5, -0.5]])
ACTIONS = np.array([[-0.5], [0.5], [0.9], [-0.1]])
REWARDS = np.array([0.0, 3.0, -5.0, 0.0])
NEXT_OBS = np.array([[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]])
DONES = np.array([0.0, 0.0, 1.0, 0.0])
# Q_i(s, a) = w_i . [s, a] + b_i, for the two critics and their two targets.
CRITICS = ([1.0, 0.0, 2.0], 0.0), ([0.0, 2.0, -1.0], 0.5)
TARGETS = ([0.5, 0.5, 1.0], 0.0), ([1.0, -1.0, 0.5], 0.2)


def _linear_model(cls, asrn: ASRNConfig):
    extra = dict(ent_coef=ALPHA) if cls is ASRNSAC else dict(policy_delay=1)
    model = cls(
        "MlpPolicy",
        DummyVecEnv([lambda: ContinuousDeepBanditEnv(n_features=2)]),
        asrn=asrn,
        gamma=GAMMA,
        **linear_model_kwargs(),
        **extra,
    )
    with th.no_grad():
        for critic, values in ((model.critic, CRITICS), (model.critic_target, TARGETS)):
            for q_net, (w, b) in zip(critic.q_networks, values, strict=True):
                q_net[0].weight.copy_(th.tensor([w]))
                q_net[0].bias.copy_(th.tensor([b]))
    replay_fixed_batch(model, OBS, ACTIONS, REWARDS, NEXT_OBS, DONES)
    return model


def _linear(critic, x: np.ndarray) -> list[np.ndarray]:
    return [x @ q[0].weight.detach().numpy()[0] + q[0].bias.detach().numpy()[0] for q in critic.q_networks]


def _next_action(model) -> tuple[np.ndarray, np.ndarray]:
    """The next action (and SAC's log-probability) the coming step draws, from torch's random state now."""
    state = th.get_rng_state()
    with th.no_grad():
        if isinstance(model, ASRNSAC):
            model.actor.action_log_prob(th.tensor(OBS, dtype=th.float32))  # the step's first draw
            action, log_prob = model.actor.action_log_prob(th.tensor(NEXT_OBS, dtype=th.float32))
            result = action.numpy(), log_prob.numpy().ravel()
        else:
            eps = th.empty((4, 1)).normal_(0, model.target_policy_noise).clamp(-0.5, 0.5).numpy()
            layer = model.actor_target.mu[0]  # mu_target(s') = tanh(W s' + b)
            mu = np.tanh(NEXT_OBS @ layer.weight.numpy().T + layer.bias.numpy())
            result = np.clip(mu + eps, -1.0, 1.0), np.zeros(4)
    th.set_rng_state(state)
    return result


def _by_hand(model) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """The target y, ``v = |y - Q_1(s,a)|`` and both critics' Q(s,a) of the coming step, by hand."""
    next_action, log_prob = _next_action(model)
    next_q = np.minimum(*_linear(model.critic_target, np.hstack([NEXT_OBS, next_action])))
    if isinstance(model, ASRNSAC):
        next_q = next_q - ALPHA * log_prob
    y = REWARDS + GAMMA * (1 - DONES) * next_q
    q = _linear(model.critic, np.hstack([OBS, ACTIONS]))
    return y, np.abs(y - q[0]), q


def _critic_loss(model, y: np.ndarray, q: list[np.ndarray]) -> float:
    per_critic = [np.mean((qi - y) ** 2) for qi in q]
    return (0.5 if isinstance(model, ASRNSAC) else 1.0) * sum(per_critic)


@pytest.mark.parametrize("cls", [ASRNSAC, ASRNTD3], ids=IDS)
def test_td_errors_and_noised_targets_by_hand(cls):
    model = _linear_model(cls, ASRNConfig(calibration=4, n_bins=2))
    y, v, q = _by_hand(model)
    model.train(gradient_steps=1, batch_size=4)  # calibration: the 4 pairs are recorded
    td = model.last_td
    np.testing.assert_allclose(td.v, v, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(td.rewards_used, REWARDS)
    assert model.logger.name_to_value["train/critic_loss"] == pytest.approx(_critic_loss(model, y, q), rel=1e-5)
    scheme = model.asrn_scheme
    assert scheme.seen == 4 and not scheme.calibrated
    expected_fit = fit(td.v, REWARDS, n_bins=2)

    # Step 2: under the critics as they are now; the first reward is the one the fit happens at.
    y, v, q = _by_hand(model)
    rng = copy.deepcopy(scheme.rng)
    model.train(gradient_steps=1, batch_size=4)
    np.testing.assert_allclose(scheme.edges, expected_fit.edges)
    np.testing.assert_allclose(scheme.N, expected_fit.N)
    assert expected_fit.N.max() > 0
    noise = np.zeros(4)
    noise[1:] = expected_fit.noise_std(v[1:]) * rng.standard_normal(3)
    td = model.last_td
    np.testing.assert_allclose(td.v, v, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(td.rewards_used, REWARDS + noise, rtol=1e-6)
    np.testing.assert_allclose(td.td_used, np.abs(y + noise - q[0]), rtol=1e-4, atol=1e-5)
    assert model.logger.name_to_value["train/critic_loss"] == pytest.approx(_critic_loss(model, y + noise, q), rel=1e-4)
    assert not np.allclose(noise, 0.0) and td.actions.shape == (4, 1)


# --------------------------------------------------------------------------------------------
# Equality with SB3, store-time noise, refusals
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("parent", "cls"), PAIRS, ids=IDS)
@pytest.mark.parametrize("n_envs", [1, 2])
def test_asrn_off_gives_sb3_weights_exactly(parent, cls, n_envs):
    steps = 100
    plain = parent("MlpPolicy", _env(n_envs), seed=7, **_small()).learn(steps)
    variants = {
        "off": {},
        # The copied gradient step (taken when recording or noising) changes nothing while calibrating,
        "recording": dict(record_td=True),
        "calibrating": dict(asrn=ASRNConfig(calibration=10**7)),
        # and store-time scoring leaves torch's random stream as it found it.
        "store, calibrating": dict(asrn=ASRNConfig(calibration=10**7), noise_timing="store"),
    }
    for name, extra in variants.items():
        model = cls("MlpPolicy", _env(n_envs), seed=7, **_small(**extra)).learn(steps)
        assert same(weights(plain), weights(model)), name
    on = cls("MlpPolicy", _env(n_envs), seed=7, asrn=ASRNConfig(calibration=80, n_bins=2), **_small()).learn(steps)
    assert on.asrn_scheme.calibrated and on.asrn_scheme.noised > 0
    assert not same(weights(plain), weights(on))


@pytest.mark.parametrize("cls", [ASRNSAC, ASRNTD3], ids=IDS)
def test_store_timing_noises_the_buffer_once(cls):
    asrn = ASRNConfig(calibration=20, n_bins=2)
    model = cls("MlpPolicy", _env(2), seed=2, asrn=asrn, noise_timing="store", **_small()).learn(120)
    scheme = model.asrn_scheme
    assert scheme.seen == 120 - LEARNING_STARTS and scheme.calibrated and scheme.noised > 0
    buf = model.replay_buffer
    n = buf.pos
    boring = buf.actions[:n, :, 0] < 0.0
    early = np.arange(n)[:, None] < LEARNING_STARTS // 2  # buffer rows are steps of both envs
    assert np.all(buf.rewards[:n][boring & early] == 0)
    assert np.any(buf.rewards[:n][boring & ~early] != 0)


@pytest.mark.parametrize("cls", [ASRNSAC, ASRNTD3], ids=IDS)
def test_refusals_and_vecnormalize(cls):
    asrn = ASRNConfig(calibration=20, n_bins=2)
    with pytest.raises(ValueError, match="noise_timing"):
        cls("MlpPolicy", _env(), asrn=asrn, noise_timing="later", **_small())
    with pytest.raises(ValueError, match="n_steps=1"):
        cls("MlpPolicy", _env(), asrn=asrn, noise_timing="store", n_steps=3, **_small())
    with pytest.raises(ValueError, match="VecNormalize"):
        cls("MlpPolicy", VecNormalize(_env()), asrn=asrn, noise_timing="store", **_small())
    # With the default timing, VecNormalize and n-step returns are fine.
    norm = cls("MlpPolicy", VecNormalize(_env(2), norm_obs=False), seed=0, asrn=asrn, n_steps=2, **_small()).learn(80)
    assert norm.asrn_scheme.calibrated and norm.asrn_scheme.noised > 0
