"""The suite's SB3 cross-check: tiny runs of SB3's DQN and PPO, the mapping of the task table's
settings onto the built SB3 models, the resumable command, and the cross-check's statistics."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from asrn import stats
from asrn._io import OutputDir, UsageError
from asrn.experiments.suite import sb3_check as sc
from asrn.experiments.suite import tasks as table

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")
pytestmark = pytest.mark.deep


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread():
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


# --------------------------------------------------------------------------------------------
# Tiny runs
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("algo", ["dqn", "ppo"])
def test_a_tiny_run_trains_evaluates_and_repeats_itself(algo):
    row = sc.run_sb3("CartPole-v1", algo, 3, eval_episodes=3, smoke=True)
    s = sc.settings("CartPole-v1", algo, smoke=True)
    assert s["steps"] < 1000  # a few hundred steps
    assert (row["task"], row["group"], row["algo"], row["variant"], row["seed"], row["engine"]) == (
        "CartPole-v1",
        "classic",
        algo,
        "none",
        3,
        "sb3",
    )
    assert len(row["eval_returns"]) == 3
    assert row["final_return"] == pytest.approx(np.mean(row["eval_returns"]))
    assert all(1 <= r <= 500 for r in row["eval_returns"])
    # SB3 runs whole rollouts: the budget, rounded up to one
    rollout = s["train_freq"] if algo == "dqn" else s["n_envs"] * s["n_steps"]
    assert row["steps"] == math.ceil(s["steps"] / rollout) * rollout
    # CartPole's episodes are short at first: many end within the run, each of length >= 8
    assert row["train_episodes"] > 5 and 8 <= row["train_return"] <= 500
    assert row["seconds"] >= row["train_seconds"] > 0
    again = sc.run_sb3("CartPole-v1", algo, 3, eval_episodes=3, smoke=True)
    for key in ("final_return", "train_return", "eval_returns", "train_episodes", "steps"):
        assert again[key] == row[key]


def test_evaluation_episodes_have_their_own_seeds():
    a, b = sc.eval_seeds(0, 32), sc.eval_seeds(1, 32)
    assert len(set(a)) == 32 and not set(a) & set(b)
    assert sc.eval_seeds(0, 4) == a[:4]


# --------------------------------------------------------------------------------------------
# The mapping, on the built models
# --------------------------------------------------------------------------------------------


def test_acrobot_ppo_is_sixteen_normalised_envs_of_256_steps():
    from stable_baselines3 import PPO
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    model, _ = sc.build_model("Acrobot-v1", "ppo", 0)
    assert isinstance(model, PPO)
    env = model.get_env()
    assert isinstance(env, VecNormalize) and isinstance(env.venv, DummyVecEnv)
    assert env.norm_obs and env.norm_reward and env.gamma == 0.99 and env.clip_obs == 10 and env.clip_reward == 10
    assert model.n_envs == 16 and model.n_steps == 256 and model.rollout_buffer.buffer_size == 256
    mons = sc.monitors(model)
    assert len(mons) == 16 and all(isinstance(m, Monitor) for m in mons)
    assert (model.batch_size, model.n_epochs, model.gamma, model.gae_lambda, model.ent_coef) == (64, 4, 0.99, 0.94, 0)
    assert (model.vf_coef, model.max_grad_norm, model.normalize_advantage) == (0.5, 0.5, True)
    assert model.lr_schedule(1.0) == model.lr_schedule(0.3) == pytest.approx(3e-4)  # constant
    assert model.clip_range(1.0) == model.clip_range(0.3) == pytest.approx(0.2)
    assert model.policy.net_arch == {"pi": [64, 64], "vf": [64, 64]}
    assert model.policy.optimizer.defaults["eps"] == 1e-5


def test_cartpole_ppo_has_linear_schedules_and_no_normaliser():
    import torch.nn as nn

    model, _ = sc.build_model("CartPole-v1", "ppo", 0)
    assert model.get_vec_normalize_env() is None
    assert model.n_envs == 8 and model.n_steps == 32 and model.batch_size == 256 and model.n_epochs == 20
    assert (model.gamma, model.gae_lambda) == (0.98, 0.8)
    assert model.lr_schedule(1.0) == pytest.approx(1e-3) and model.lr_schedule(0.25) == pytest.approx(2.5e-4)
    assert model.clip_range(1.0) == pytest.approx(0.2) and model.clip_range(0.5) == pytest.approx(0.1)
    assert model.policy.activation_fn is nn.Tanh
    policy_layers = [m.out_features for m in model.policy.mlp_extractor.policy_net if isinstance(m, nn.Linear)]
    assert policy_layers == [64, 64]


def test_cartpole_dqn_trains_every_256_steps_128_times_on_a_256x256_network():
    import torch.nn as nn
    from stable_baselines3 import DQN

    model, _ = sc.build_model("CartPole-v1", "dqn", 0)
    assert isinstance(model, DQN) and model.n_envs == 1
    assert (model.train_freq.frequency, model.train_freq.unit.value) == (256, "step")
    assert model.gradient_steps == 128 and model.policy.net_arch == [256, 256]
    widths = [(m.in_features, m.out_features) for m in model.q_net.q_net if isinstance(m, nn.Linear)]
    assert widths == [(4, 256), (256, 256), (256, 2)]
    assert (model.target_update_interval, model.tau, model.learning_starts, model.batch_size) == (10, 1.0, 1000, 64)
    assert model.replay_buffer.buffer_size == 100_000 and model.gamma == 0.99
    assert model.lr_schedule(0.5) == pytest.approx(2.3e-3)
    assert (model.exploration_fraction, model.exploration_initial_eps, model.exploration_final_eps) == (0.16, 1.0, 0.04)
    assert model.max_grad_norm == 10
    assert model.policy.optimizer.defaults["eps"] == 1e-8


def test_acrobot_dqn_keeps_gradient_steps_minus_one():
    model, _ = sc.build_model("Acrobot-v1", "dqn", 0)
    assert model.gradient_steps == -1 and model.learning_starts == 0 and model.train_freq.frequency == 4


def test_the_defaults_are_the_jax_configs_own():
    pytest.importorskip("jax")
    from asrn.jax.dqn import DQNConfig
    from asrn.jax.ppo import PPOConfig

    for algo, cls in (("dqn", DQNConfig), ("ppo", PPOConfig)):
        fields = {f.name: f.default for f in dataclasses.fields(cls)}
        assert set(fields) == set(sc.JAX_DEFAULTS[algo]) | set(sc.JAX_ONLY[algo])
        for name, value in sc.JAX_DEFAULTS[algo].items():
            assert fields[name] == value, (algo, name)


def test_the_settings_are_the_jax_agents_config():
    """For each classic task: the JAX config built from the task's row (its budget rounded to whole
    rollouts, which the JAX configs need) holds the values the SB3 model is built from."""
    pytest.importorskip("jax")
    from asrn.jax.dqn import DQNConfig
    from asrn.jax.ppo import PPOConfig

    for task in (t for t in table.TASKS.values() if t.group == "classic"):
        for algo, cls in (("dqn", DQNConfig), ("ppo", PPOConfig)):
            hyper = dict(task.hyper[algo])
            probe = cls(**hyper, steps=2**22)  # a multiple of every rollout here; the defaults for the rest
            rollout = probe.train_freq if algo == "dqn" else probe.rollout_size
            steps = math.ceil(task.budget[algo] / rollout) * rollout
            jax = dataclasses.asdict(cls(**hyper, steps=steps))
            s = sc.settings(task.id, algo)
            assert s["steps"] == task.budget[algo]
            for name, value in s.items():
                if name != "steps":
                    assert jax[name] == value, (task.id, algo, name)


def test_tasks_without_a_gymnasium_env_are_refused():
    with pytest.raises(UsageError, match="no Gymnasium environment"):
        sc.settings("Catch-bsuite", "dqn")
    with pytest.raises(UsageError, match="did you mean CartPole-v1"):
        sc.settings("CartPole-v2", "ppo")


# --------------------------------------------------------------------------------------------
# The command: resume, refusals
# --------------------------------------------------------------------------------------------


def _fake_job(calls):
    def job(task_id, algo, seed, eval_episodes, smoke):
        calls.append((task_id, algo, seed))
        return {
            "task": task_id,
            "group": "classic",
            "algo": algo,
            "variant": "none",
            "seed": seed,
            "final_return": 100.0 + seed,
            "train_return": 50.0 + seed,
            "engine": "sb3",
            "seconds": 1.0,
            "steps": 512,
        }

    return job


def test_a_resumed_call_computes_only_the_missing_runs(tmp_path, monkeypatch, capsys):
    calls: list = []
    monkeypatch.setattr(sc, "_job", _fake_job(calls))
    argv = ["--tasks", "CartPole-v1", "--algo", "ppo", "dqn", "--smoke", "--out", str(tmp_path / "o")]
    assert sc.main([*argv, "--seeds", "2"]) == 0  # an interrupted call: 2 of 3 seeds
    first = sorted(calls)
    assert first == [("CartPole-v1", a, k) for a in ("dqn", "ppo") for k in (0, 1)]
    kept = (tmp_path / "o" / sc.run_name("CartPole-v1", "ppo", 0)).read_bytes()
    calls.clear()
    assert sc.main([*argv, "--seeds", "3"]) == 0
    assert sorted(calls) == [("CartPole-v1", "dqn", 2), ("CartPole-v1", "ppo", 2)]
    assert (tmp_path / "o" / sc.run_name("CartPole-v1", "ppo", 0)).read_bytes() == kept
    lines = (tmp_path / "o" / "runs.csv").read_text().splitlines()
    assert lines[0] == ",".join(sc.COLUMNS)
    assert [ln.split(",")[2:5] for ln in lines[1:]] == [[a, "none", str(k)] for a in ("ppo", "dqn") for k in range(3)]
    calls.clear()
    assert sc.main([*argv, "--seeds", "3"]) == 0  # all there: nothing computed, runs.csv rewritten
    assert calls == []
    out = capsys.readouterr().out
    assert "6 of 6 runs found" in out and "0 runs computed" in out and "[6/6] CartPole-v1 dqn seed 2" in out


def test_a_run_file_with_other_settings_is_refused_then_recomputed_with_force(tmp_path, monkeypatch, capsys):
    calls: list = []
    monkeypatch.setattr(sc, "_job", _fake_job(calls))
    base = ["--tasks", "CartPole-v1", "--algo", "dqn", "--seeds", "1", "--out", str(tmp_path / "o")]
    assert sc.main([*base, "--smoke"]) == 0
    calls.clear()
    assert sc.main(base) == 2  # the full budget is another run than the smoke one
    assert "other settings" in capsys.readouterr().err and calls == []
    assert sc.main([*base, "--force"]) == 0 and calls == [("CartPole-v1", "dqn", 0)]
    record = json.loads((tmp_path / "o" / sc.run_name("CartPole-v1", "dqn", 0)).read_text())
    assert record["spec"]["smoke"] is False and record["spec"]["settings"]["steps"] == 50_000


def test_bad_input_is_refused_before_anything_is_written(tmp_path, capsys):
    out = tmp_path / "never"
    for argv in (["--tasks", "Catch-bsuite"], ["--seeds", "0"], ["--workers", "0"]):
        assert sc.main([*argv, "--out", str(out)]) == 2
        assert capsys.readouterr().err.startswith("error: ")
    assert not out.exists()


@pytest.mark.slow
def test_a_pool_of_workers_gives_the_in_process_numbers(tmp_path):
    seeds = [0, 1]
    pooled, computed = sc.run_many(
        OutputDir(tmp_path / "pool"), ["CartPole-v1"], ["ppo"], seeds, workers=2, eval_episodes=2, smoke=True
    )
    assert computed == 2
    for seed, row in zip(seeds, pooled, strict=True):
        alone = sc.run_sb3("CartPole-v1", "ppo", seed, eval_episodes=2, smoke=True)
        assert (row["seed"], row["final_return"], row["train_return"]) == (
            seed,
            alone["final_return"],
            alone["train_return"],
        )


# --------------------------------------------------------------------------------------------
# The cross-check
# --------------------------------------------------------------------------------------------


def _rows(values, algo="dqn", task="CartPole-v1", variant="none", as_text=False):
    out = []
    for seed, v in enumerate(values):
        row = {"task": task, "algo": algo, "variant": variant, "seed": seed, "final_return": v}
        out.append({k: str(x) for k, x in row.items()} if as_text else row)
    return out


def test_cross_check_on_synthetic_rows():
    rng = np.random.default_rng(0)
    x, y, z = rng.normal(100, 5, 12), rng.normal(100, 5, 10), rng.normal(160, 5, 10)
    jax = [*_rows(x, as_text=True), *_rows(z, algo="ppo", as_text=True), *_rows(x + 1000, variant="asrn")]
    sb3 = [*_rows(y), *_rows(x, algo="ppo"), *_rows(y, task="Acrobot-v1")]  # Acrobot: no JAX runs
    results = sc.cross_check(jax, sb3, n_resamples=2000)
    assert [(r["task"], r["algo"]) for r in results] == [("CartPole-v1", "dqn"), ("CartPole-v1", "ppo")]
    same, apart = results
    assert same["jax"]["seeds"] == 12 and same["sb3"]["seeds"] == 10  # the asrn rows left out
    assert same["jax"]["mean"] == pytest.approx(x.mean()) and same["sb3"]["mean"] == pytest.approx(y.mean())
    assert same["jax"]["iqm"] == pytest.approx(stats.iqm(x))
    assert same["jax"]["low"] < x.mean() < same["jax"]["high"]
    assert same["difference"]["value"] == pytest.approx(x.mean() - y.mean())
    direct = np.mean([(a > b) + 0.5 * (a == b) for a in x for b in y])
    assert same["p_jax_better"]["value"] == pytest.approx(direct)
    assert same["verdict"] == "agree"
    assert apart["difference"]["low"] > 40 and apart["verdict"] == "jax higher"
    assert apart["p_jax_better"]["value"] == 1.0
    assert sc.cross_check(_rows(y), _rows(z))[0]["verdict"] == "jax lower"
    table_md = sc.cross_markdown(results)
    assert table_md.count("\n") == 4 and "| CartPole-v1 | ppo |" in table_md and "| 12 / 10 | agree |" in table_md
    assert f"{x.mean() - y.mean():+.1f}" in table_md


def test_the_unpaired_difference_of_constant_runs_is_exact():
    d = sc.unpaired_difference(np.full(10, 500.0), np.full(7, 480.0))
    assert (d["value"], d["low"], d["high"]) == (20.0, 20.0, 20.0)
    agree = sc.cross_check(_rows([500.0] * 10), _rows([500.0] * 10))[0]
    assert agree["verdict"] == "agree" and agree["p_jax_better"]["value"] == 0.5


@pytest.mark.parametrize("algo", ["dqn", "ppo"])
def test_the_evaluation_is_sb3s_own_evaluate_policy(algo, monkeypatch):
    """Seeded episodes: evaluate() gives what SB3's evaluate_policy gives on an env reset with the
    same seed; PPO here with VecNormalize (as Acrobot's), evaluated through a frozen copy of its
    statistics, which the raw observations would not reproduce."""
    import copy

    import gymnasium as gym
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    settings = sc.settings
    if algo == "ppo":
        monkeypatch.setattr(sc, "settings", lambda *a, **k: {**settings(*a, **k), "normalize": True})
    model, s = sc.build_model("CartPole-v1", algo, 0, smoke=True)
    model.learn(int(s["steps"]))
    norm = model.get_vec_normalize_env()
    assert (norm is not None) == (algo == "ppo")
    before = None if norm is None else (norm.obs_rms.mean.copy(), norm.obs_rms.count)
    seeds = sc.eval_seeds(0, 4)
    ours = sc.evaluate(model, "CartPole-v1", seeds)

    def sb3_returns(normalised: bool) -> list[float]:
        out = []
        for seed in seeds:
            venv = DummyVecEnv([lambda: Monitor(gym.make("CartPole-v1"))])
            if normalised:
                venv = VecNormalize(venv, training=False, norm_reward=False)
                venv.obs_rms = copy.deepcopy(norm.obs_rms)
            venv.seed(seed)
            out.append(evaluate_policy(model, venv, n_eval_episodes=1, deterministic=True)[0])
        return out

    assert ours.tolist() == sb3_returns(norm is not None)
    if norm is not None:
        assert sb3_returns(False) != ours.tolist()  # the normalisation matters to this policy
        assert np.array_equal(norm.obs_rms.mean, before[0]) and norm.obs_rms.count == before[1]  # frozen
