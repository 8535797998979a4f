"""What every ASRN deep learner shares: lazy import, SB3's signatures, the pinned SB3 sources,
save/load that continues identically, the logger (csv and tensorboard) and callbacks."""

from __future__ import annotations

import csv
import inspect
import json
import subprocess
import sys
import zipfile

import numpy as np
import pytest

th = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

import stable_baselines3 as sb3  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402
from stable_baselines3.common.logger import configure  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

import asrn.learners as learners  # noqa: E402
from asrn.envs.deep_bandit import ContinuousDeepBanditEnv, DeepBanditEnv  # noqa: E402
from asrn.learners._sb3 import SB3_SOURCES, source_digest  # noqa: E402
from asrn.scheme import ASRNConfig  # noqa: E402
from sb3_support import one_torch_thread, same, weights  # noqa: E402, F401

pytestmark = pytest.mark.deep

ALGOS = ["dqn", "ppo", "a2c", "sac", "td3"]
OFF_POLICY = {"dqn", "sac", "td3"}
# Tiny settings per algorithm, and ASRN's K reached within the first learn() below.
SETTINGS = {
    "dqn": dict(learning_starts=30, batch_size=8, buffer_size=500, train_freq=1, target_update_interval=20),
    "ppo": dict(n_steps=16, batch_size=16, n_epochs=2),
    "a2c": dict(n_steps=8),
    "sac": dict(learning_starts=30, batch_size=8, buffer_size=500),
    "td3": dict(learning_starts=30, batch_size=8, buffer_size=500),
}
CALIBRATION = {"dqn": 80, "ppo": 32, "a2c": 32, "sac": 80, "td3": 80}


def _env(algo: str):
    env_cls = ContinuousDeepBanditEnv if algo in ("sac", "td3") else DeepBanditEnv
    return DummyVecEnv([lambda: env_cls(n_features=3, episode_length=10)])


def _model(algo: str, **extra):
    cls = getattr(learners, f"ASRN{algo.upper()}")
    kwargs = dict(policy_kwargs=dict(net_arch=[8]), device="cpu", seed=3, **SETTINGS[algo])
    return cls("MlpPolicy", _env(algo), **kwargs, **extra)


def test_importing_asrn_learners_does_not_import_torch():
    code = (
        "import sys, asrn.learners as L\n"
        "assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules\n"
        "names = ['ASRNDQN', 'ASRNPPO', 'ASRNA2C', 'ASRNSAC', 'ASRNTD3']\n"
        "assert set(names) <= set(L.__all__) and set(names) <= set(dir(L))\n"
        "L.ASRNPPO\n"
        "assert 'torch' in sys.modules\n"
        "from asrn.learners import ASRNDQN, ASRNA2C, ASRNSAC, ASRNTD3\n"
        "try:\n    L.NoSuchLearner\nexcept AttributeError:\n    pass\nelse:\n    raise SystemExit('no error')\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr


@pytest.mark.parametrize("algo", ALGOS)
def test_signature_is_the_parents_plus_asrn(algo):
    cls, parent = getattr(learners, f"ASRN{algo.upper()}"), getattr(sb3, algo.upper())
    assert issubclass(cls, parent)
    params = inspect.signature(cls).parameters
    added = ("asrn", "noise_timing", "record_td")
    assert list(inspect.signature(parent).parameters) == [p for p in params if p not in added]
    assert params["asrn"].default is None and params["record_td"].default is False
    assert ("noise_timing" in params) == (algo in OFF_POLICY)
    # The SB3 arguments go through, positionally too.
    model = cls("MlpPolicy", _env(algo), 1e-3, device="cpu", **SETTINGS[algo])
    assert model.learning_rate == 1e-3 and model.asrn_scheme is None


@pytest.mark.parametrize("target", sorted(SB3_SOURCES))
def test_sb3_sources_the_adapters_follow_are_unchanged(target):
    recorded, what = SB3_SOURCES[target]
    assert source_digest(target) == recorded, (
        f"{target} differs from the stable-baselines3 {sb3.__version__} source asrn was written against: "
        f"{what}. Re-check that code against the new source, then record the new digest in "
        "asrn.learners._sb3.SB3_SOURCES."
    )


@pytest.mark.parametrize("algo", ALGOS)
def test_save_load_continues_identically(tmp_path, algo):
    model = _model(algo, asrn=ASRNConfig(calibration=CALIBRATION[algo], n_bins=2)).learn(96)
    assert model.asrn_scheme.calibrated and model.asrn_scheme.noised > 0
    model.save(tmp_path / "model.zip")
    with zipfile.ZipFile(tmp_path / "model.zip") as zf:
        data = json.loads(zf.read("data"))
    # The scheme is stored as plain JSON inside SB3's zip, not pickled.
    assert data["_asrn_state"]["format"] == "asrn-state"
    assert "asrn_scheme" not in data and "asrn_config" not in data
    loaded = type(model).load(tmp_path / "model.zip", env=_env(algo), device="cpu")
    if algo in OFF_POLICY:
        model.save_replay_buffer(tmp_path / "buffer.pkl")
        loaded.load_replay_buffer(tmp_path / "buffer.pkl")
    assert loaded.asrn_scheme.state_dict() == model.asrn_scheme.state_dict()
    assert loaded.asrn_config == model.asrn_config and same(weights(loaded), weights(model))
    # Both go on from a fresh environment and the seeded global generators, as load() left them.
    model.set_env(_env(algo))
    for m in (model, loaded):
        m.set_random_seed(3)
        m.learn(64, reset_num_timesteps=False)
    assert loaded.asrn_scheme.state_dict() == model.asrn_scheme.state_dict()
    assert same(weights(loaded), weights(model))
    assert loaded.asrn_scheme.noised > data["_asrn_state"]["noised"]


@pytest.mark.parametrize("algo", ALGOS)
def test_logger_tensorboard_and_callbacks(tmp_path, algo):
    pytest.importorskip("tensorboard")
    calls = []

    class Count(BaseCallback):
        def _on_step(self) -> bool:
            calls.append(self.model.asrn_scheme.calibrated)
            return True

    asrn = ASRNConfig(calibration=CALIBRATION[algo], n_bins=2)
    model = _model(algo, asrn=asrn, tensorboard_log=str(tmp_path / "tb"))
    model.learn(160, callback=[Count()], log_interval=1, tb_log_name="run")
    assert len(calls) == 160 and not calls[0] and calls[-1]
    assert list((tmp_path / "tb").glob("run_1/events.out.tfevents.*"))
    model.set_logger(configure(str(tmp_path / "csv"), ["csv"]))
    model.learn(96, log_interval=1, reset_num_timesteps=False)
    with open(tmp_path / "csv" / "progress.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {"asrn/calibrated", "asrn/seen", "asrn/mean_abs_noise", "asrn/noise_rms"} <= set(rows[-1])
    assert {"asrn/edge_1", "asrn/S_1", "asrn/N_1"} <= set(rows[-1])
    assert rows[-1]["asrn/calibrated"] == "1"
    assert float(rows[-1]["asrn/N_0"]) == pytest.approx(float(model.asrn_scheme.N[0]))


@pytest.mark.parametrize("algo", ALGOS)
def test_uniform_matched_control_goes_through_the_same_plumbing(algo):
    # ASRNConfig(uniform_sigma=...): the same timing and plumbing, one sigma in every bin.
    asrn = ASRNConfig(calibration=CALIBRATION[algo], n_bins=2, uniform_sigma=0.7)
    model = _model(algo, asrn=asrn, record_td=True).learn(96)
    scheme = model.asrn_scheme
    assert scheme.noised > 0 and scheme.noise_rms == pytest.approx(0.7)
    td = model.last_td
    assert not np.array_equal(td.rewards, td.rewards_used)
