"""ASRNPPO and ASRNA2C: hand-computed v and noised advantages, the truncation bootstrap kept out of
the noise, equality with SB3's classes, save/load, vectorised envs and VecNormalize."""

from __future__ import annotations

import copy

import numpy as np
import pytest

th = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from stable_baselines3 import A2C, PPO  # noqa: E402
from stable_baselines3.common.buffers import RolloutBuffer  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402
from stable_baselines3.common.logger import configure  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

from asrn.envs.deep_bandit import DeepBanditEnv  # noqa: E402
from asrn.learners import ASRNA2C, ASRNPPO  # noqa: E402
from asrn.learners.onpolicy import ASRNRolloutBuffer  # noqa: E402
from asrn.scheme import ASRNConfig  # noqa: E402
from sb3_support import one_torch_thread, same, weights  # noqa: E402, F401

pytestmark = pytest.mark.deep

PAIRS = [(PPO, ASRNPPO, dict(n_steps=16, batch_size=16, n_epochs=2)), (A2C, ASRNA2C, dict(n_steps=8))]
IDS = ["ppo", "a2c"]
TINY = dict(policy_kwargs=dict(net_arch=[8]), device="cpu")


def _env(n_envs: int = 1, episode_length: int = 6):
    return DummyVecEnv([lambda: DeepBanditEnv(n_features=3, episode_length=episode_length) for _ in range(n_envs)])


# --------------------------------------------------------------------------------------------
# One rollout, by hand
# --------------------------------------------------------------------------------------------

# Four transitions of one env, gamma 0.5, GAE lambda 0 (so an advantage is the one-step delta).
# Transition 1 ends its episode by a time-limit truncation: SB3 folds gamma V(s_final) = 0.5 * 4
# into its stored reward; the raw reward is apart.
GAMMA, V_FINAL = 0.5, 4.0
VALUES = [1.0, 2.0, 0.5, -1.0]
LAST_VALUE = 3.0
EPISODE_STARTS = [0.0, 0.0, 1.0, 0.0]
BOOTSTRAP = [0.0, GAMMA * V_FINAL, 0.0, 0.0]
RAW_1 = [0.0, 3.0, -5.0, 0.0]
# delta_t = r_t + bootstrap_t + gamma (1 - done_t) V(s_t+1) - V(s_t), with V(s_t+1) = [2, .5, -1, 3]
# and (1 - done_t) = [1, 0, 1, 1]: [0 + 1 - 1, 3 + 2 - 2, -5 - .5 - .5, 0 + 1.5 + 1]:
DELTA_1 = [0.0, 3.0, -6.0, 2.5]
# Quantile fit of (|delta|, raw r) with 2 bins: v 0, 2.5 | 3, 6 -> edges [0, 3]; rewards 0, 0 | 3, -5
# -> S = [0, 4], N = [4, 0]. (With the folded reward 5 in place of 3, S_1 would be 5.)
EDGES, S_FIT, N_FIT = [0.0, 3.0], [0.0, 4.0], [4.0, 0.0]
# A later rollout: deltas [1 + 1 - 1, 0 + 2 - 2, 0 - .5 - .5, 0 + 1.5 + 1], all in bin 0 (N = 4).
RAW_2 = [1.0, 0.0, 0.0, 0.0]
DELTA_2 = [1.0, 0.0, -1.0, 2.5]


def _hand_model(cls=ASRNPPO):
    extra = dict(batch_size=4) if cls is ASRNPPO else {}
    return cls(
        "MlpPolicy",
        DummyVecEnv([lambda: DeepBanditEnv(n_features=2)]),
        n_steps=4,
        gamma=GAMMA,
        gae_lambda=0.0,
        asrn=ASRNConfig(calibration=4, n_bins=2),
        record_td=True,
        seed=0,
        device="cpu",
        **extra,
    )


def _rollout(buffer, raw) -> None:
    """Fill ``buffer`` as collect_rollouts does (raw rewards apart, bootstrap folded) and end it."""
    buffer.reset()
    for t in range(4):
        buffer.raw_rewards[buffer.pos] = [raw[t]]  # what the recording callback does
        folded = np.array([raw[t] + BOOTSTRAP[t]], dtype=np.float32)
        action = np.array([[0]])
        buffer.add(np.zeros((1, 2)), action, folded, np.array([EPISODE_STARTS[t]]), th.tensor([VALUES[t]]), th.zeros(1))
    buffer.compute_returns_and_advantage(th.tensor([[LAST_VALUE]]), np.array([False]))


@pytest.mark.parametrize("cls", [ASRNPPO, ASRNA2C], ids=IDS)
def test_rollout_by_hand(cls):
    model = _hand_model(cls)
    buffer = model.rollout_buffer
    scheme = model.asrn_scheme
    # The first rollout comes before any policy update: unchanged and unrecorded.
    _rollout(buffer, RAW_1)
    assert scheme.seen == 0
    np.testing.assert_allclose(model.last_td.v, np.abs(DELTA_1))
    model._n_updates = 1
    _rollout(buffer, RAW_1)  # calibration: the 4 raw rewards are recorded
    np.testing.assert_allclose(model.last_td.v, np.abs(DELTA_1))
    np.testing.assert_allclose(buffer.advantages.ravel(), DELTA_1)
    assert scheme.seen == 4 and not scheme.calibrated
    np.testing.assert_array_equal(scheme.state_dict()["buffer_r"], RAW_1)  # raw, not folded

    rng = copy.deepcopy(scheme.rng)
    _rollout(buffer, RAW_2)  # the fit happens at its first reward, which passes; the others are noised
    np.testing.assert_allclose(scheme.edges, EDGES)
    np.testing.assert_allclose(scheme.S, S_FIT)
    np.testing.assert_allclose(scheme.N, N_FIT)
    noise = np.zeros(4)
    noise[1:] = N_FIT[0] * rng.standard_normal(3)
    td = model.last_td
    np.testing.assert_allclose(td.v, np.abs(DELTA_2), atol=1e-6)
    np.testing.assert_allclose(td.rewards, RAW_2)
    np.testing.assert_allclose(td.rewards_used, np.add(RAW_2, noise))
    # The stored rewards keep the bootstrap term, unchanged: only the raw reward got the noise.
    np.testing.assert_allclose(buffer.rewards.ravel(), np.add(RAW_2, BOOTSTRAP) + noise, rtol=1e-6)
    np.testing.assert_allclose(buffer.advantages.ravel(), np.add(DELTA_2, noise), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(buffer.returns.ravel(), np.add(DELTA_2, noise) + VALUES, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(td.td_used, np.abs(np.add(DELTA_2, noise)), rtol=1e-6, atol=1e-6)
    assert scheme.noised == 3
    model.set_logger(configure(folder=None, format_strings=[]))
    model._record_asrn()  # what dump_logs() records
    assert model.logger.name_to_value["asrn/mean_abs_noise"] == pytest.approx(np.abs(noise).sum() / 3)


def test_noised_advantages_are_sb3_gae_of_the_noised_rewards():
    # With GAE lambda > 0, the advantages are SB3's own GAE run on the noised (bootstrap-folded) rewards.
    model = _hand_model(ASRNPPO)
    model.gae_lambda = model.rollout_buffer.gae_lambda = 0.8
    model._n_updates = 1
    for raw in (RAW_1, RAW_2):
        _rollout(model.rollout_buffer, raw)
    noised = model.rollout_buffer
    plain = RolloutBuffer(4, noised.observation_space, noised.action_space, device="cpu", gamma=GAMMA, gae_lambda=0.8)
    for t in range(4):
        plain.add(
            np.zeros((1, 2)), np.array([[0]]), noised.rewards[t], np.array([EPISODE_STARTS[t]]),
            th.tensor([VALUES[t]]), th.zeros(1),
        )  # fmt: skip
    plain.compute_returns_and_advantage(th.tensor([[LAST_VALUE]]), np.array([False]))
    assert not np.allclose(noised.rewards.ravel(), np.add(RAW_2, BOOTSTRAP))
    np.testing.assert_array_equal(noised.advantages, plain.advantages)


# --------------------------------------------------------------------------------------------
# A real rollout: truncations, counts, equality with SB3
# --------------------------------------------------------------------------------------------


class _Snapshot(BaseCallback):
    """At the end of each rollout (after ASRN, before the update): the stored and the used rewards."""

    def __init__(self):
        super().__init__()
        self.rows: list[tuple[np.ndarray, ...]] = []  # stored, episode ends, used, raw

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        buf = self.model.rollout_buffer
        # An episode start after step t (or the last step's done) marks transition t as its episode's end.
        ends = np.concatenate([buf.episode_starts[1:], self.locals["dones"][None, :]]).astype(bool)
        td = self.model.last_td
        used, raw = td.rewards_used.reshape(ends.shape), td.rewards.reshape(ends.shape)
        self.rows.append((buf.rewards.copy(), ends, used, raw))


@pytest.mark.parametrize(("parent", "cls", "kw"), PAIRS, ids=IDS)
def test_truncation_bootstrap_is_not_noised(parent, cls, kw):
    snap = _Snapshot()
    asrn = ASRNConfig(calibration=16, n_bins=2)
    model = cls("MlpPolicy", _env(2, episode_length=5), seed=1, asrn=asrn, record_td=True, **kw, **TINY)
    model.learn(kw["n_steps"] * 2 * 6, callback=snap)
    assert model.asrn_scheme.noised > 0
    for stored, truncated, used, raw in snap.rows[3:]:  # rollouts after the fit
        # Every episode end of the deep bandit is a time-limit truncation.
        bootstrap = stored.astype(np.float64) - used
        # No bootstrap where the episode goes on; a bootstrap gamma V(s_final) at each truncation.
        np.testing.assert_allclose(bootstrap[~truncated], 0.0, atol=1e-4)
        assert np.all(np.abs(bootstrap[truncated]) > 0)
        boring = raw == 0.0
        assert np.any(used[boring] != 0.0)  # the boring rewards were noised


@pytest.mark.parametrize(("parent", "cls", "kw"), PAIRS, ids=IDS)
@pytest.mark.parametrize("n_envs", [1, 2])
def test_asrn_off_gives_sb3_weights_exactly(parent, cls, kw, n_envs):
    steps = kw["n_steps"] * n_envs * 4
    plain = parent("MlpPolicy", _env(n_envs), seed=7, **kw, **TINY).learn(steps)
    off = cls("MlpPolicy", _env(n_envs), seed=7, **kw, **TINY).learn(steps)
    recording = cls("MlpPolicy", _env(n_envs), seed=7, record_td=True, **kw, **TINY).learn(steps)
    calibrating = cls("MlpPolicy", _env(n_envs), seed=7, asrn=ASRNConfig(calibration=10**7), **kw, **TINY).learn(steps)
    assert same(weights(plain), weights(off))
    assert same(weights(plain), weights(recording)) and recording.last_td is not None
    assert same(weights(plain), weights(calibrating))
    # Calibration counts rollout transitions from the second rollout on.
    assert calibrating.asrn_scheme.seen == steps - kw["n_steps"] * n_envs
    asrn = ASRNConfig(calibration=kw["n_steps"] * n_envs, n_bins=2)
    on = cls("MlpPolicy", _env(n_envs), seed=7, asrn=asrn, **kw, **TINY)
    on.learn(steps)
    assert on.asrn_scheme.calibrated and on.asrn_scheme.noised > 0
    assert not same(weights(plain), weights(on))


def test_vecnormalize_scores_the_normalised_rewards():
    venv = VecNormalize(_env(2), norm_obs=False, norm_reward=True)
    asrn = ASRNConfig(calibration=16, n_bins=2)
    model = ASRNA2C("MlpPolicy", venv, seed=0, asrn=asrn, record_td=True, n_steps=8, **TINY)
    model.learn(8 * 2 * 4)
    assert model.asrn_scheme.calibrated and model.asrn_scheme.noised > 0
    assert not np.array_equal(model.last_td.rewards, model.last_td.rewards_used)
    # The raw rewards ASRN saw in the last step are the normalised ones SB3 learns from.
    last = model.last_td.rewards.reshape(8, 2)[-1]
    np.testing.assert_allclose(last, venv.normalize_reward(venv.get_original_reward()), rtol=1e-5)


def test_custom_rollout_buffer_must_keep_raw_rewards():
    class Mine(RolloutBuffer):
        pass

    class Ok(ASRNRolloutBuffer):
        pass

    with pytest.raises(ValueError, match="ASRNRolloutBuffer"):
        ASRNPPO("MlpPolicy", _env(), rollout_buffer_class=Mine, n_steps=8, batch_size=8, **TINY)
    model = ASRNPPO("MlpPolicy", _env(), rollout_buffer_class=Ok, n_steps=8, batch_size=8, **TINY)
    assert type(model.rollout_buffer) is Ok
