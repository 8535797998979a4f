"""The FLOP counting of benchmarks/bench_suite.py's compute ceiling, on tiny configs counted by hand."""

import importlib.util
import os
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_suite.py"


@pytest.fixture(scope="module")
def bench():
    """The script as a module; the ``XLA_FLAGS``, ``sys.path`` and ``bench_jax`` it sets on import are put back."""
    flags, path, had = os.environ.get("XLA_FLAGS"), list(sys.path), "bench_jax" in sys.modules
    spec = importlib.util.spec_from_file_location("bench_suite_under_test", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        if flags is None:
            os.environ.pop("XLA_FLAGS", None)
        else:
            os.environ["XLA_FLAGS"] = flags
        sys.path[:] = path
        if not had:
            sys.modules.pop("bench_jax", None)


# obs 3 -> hidden 4 -> 2 actions: [3,4] and [4,2], one row forward 2 * (3*4 + 4*2) = 40 FLOPs.
# The value MLP, obs 3 -> 4 -> 1: 2 * (3*4 + 4*1) = 32 FLOPs.


def test_dense_and_forward(bench):
    assert bench.dense_flops(5, 3, 4) == 120
    layers = bench.mlp_layers(3, (4,), 2)
    assert layers == [(3, 4), (4, 2)]
    assert bench.forward_flops(layers) == 40
    assert bench.forward_flops(layers, rows=5) == 200
    assert bench.mlp_layers(3, (), 2) == [(3, 2)]
    with pytest.raises(ValueError):
        bench.mlp_layers(0, (4,), 2)


def test_dqn_counts(bench):
    # per update 4 forwards of the batch (online forward + backward = 3, the target's 1): 4 * 5 * 40 = 800
    c = bench.dqn_flops(3, 2, (4,), batch_size=5, train_freq=4, gradient_steps=2)
    assert c.per_step == pytest.approx(2 / 4 * 800 + 40)  # + one forward to act
    assert (c.forward, c.batch, c.layer) == (40, 5, (3, 4))
    # gradient_steps -1: as many as train_freq, one update per env step
    assert bench.dqn_flops(3, 2, (4,), 5, 4, -1).per_step == pytest.approx(800 + 40)
    # 16 steps, 4 blocks, the first 2 before learning_starts=8: 4 updates over 16 steps
    c = bench.dqn_flops(3, 2, (4,), 5, 4, 2, steps=16, learning_starts=8)
    assert c.per_step == pytest.approx(4 * 800 / 16 + 40)
    with pytest.raises(ValueError):
        bench.dqn_flops(3, 2, (4,), 5, 4, 0)


def test_ppo_counts(bench):
    # (1 acting forward + 2 epochs x (forward + backward = 3)) x (policy 40 + value 32)
    c = bench.ppo_flops(3, 2, (4,), n_epochs=2, batch_size=8)
    assert c.per_step == pytest.approx(7 * 72)
    assert (c.forward, c.batch, c.layer) == (72, 8, (3, 4))
    assert bench.ppo_flops(3, 2, (8, 8), 1, 8).layer == (8, 8)


def test_ceiling_figures(bench):
    count = bench.FlopCount(per_step=1e7, forward=1, batch=2, layer=(3, 4), detail="")
    c = bench.ceiling(count, bench.Rate(100.0, 50.0), {"sb3": bench.Rate(1000.0, 500.0), "jax_1": bench.Rate(4e3, 2e3)})
    assert c["sb3_gflops_cpu"] == pytest.approx(10.0) and c["jax_1_gflops_wall"] == pytest.approx(20.0)
    assert c["jax_1_fraction_cpu"] == pytest.approx(0.4)
    assert c["max_per_seed_cpu"] == pytest.approx(10.0) and c["max_per_seed_wall"] == pytest.approx(10.0)
    assert c["matmul_shape"] == [2, 3, 4]
    assert "max_per_seed_cpu" not in bench.ceiling(count, bench.Rate(1.0, 1.0), {"jax_1": bench.Rate(1.0, 1.0)})


def test_config_counts(bench):
    dqn = pytest.importorskip("asrn.jax.dqn")
    ppo = pytest.importorskip("asrn.jax.ppo")
    cfg = dqn.DQNConfig(
        steps=16,
        learning_starts=8,
        batch_size=5,
        train_freq=4,
        gradient_steps=2,
        net_width=4,
        net_depth=1,
        curve_points=4,
    )
    assert bench.config_flops(cfg, "dqn", (3,), 2).per_step == pytest.approx(cfg.n_updates * 800 / 16 + 40)
    cfg = ppo.PPOConfig(
        steps=16, n_envs=2, n_steps=8, batch_size=8, n_epochs=2, net_width=4, net_depth=1, curve_points=4
    )
    assert bench.config_flops(cfg, "ppo", (3,), 2).per_step == pytest.approx(7 * 72)
    # an image of rank 3 takes the convolution under torso="auto": not counted
    with pytest.raises(ValueError, match="convolutional"):
        bench.config_flops(cfg, "ppo", (10, 10, 4), 3)
    with pytest.raises(ValueError, match="convolutional"):
        bench.config_flops(dqn.DQNConfig(torso="conv"), "dqn", (10, 10, 4), 3)


def test_cartpole_dqn(bench):
    """The suite's CartPole DQN (batch 64, train_freq 256, 128 gradient steps, 2 x 256 ReLU): about 17.2 MFLOP/step."""
    pytest.importorskip("asrn.jax.dqn")
    from asrn.experiments.suite import engine
    from asrn.experiments.suite.tasks import TASKS

    cfg = engine.agent_config(TASKS["CartPole-v1"], "dqn")
    c = bench.config_flops(cfg, "dqn", (4,), 2)
    forward = 2 * (4 * 256 + 256 * 256 + 256 * 2)
    assert c.forward == forward and c.layer == (256, 256) and c.batch == 64
    assert c.per_step == pytest.approx(cfg.n_updates * 4 * 64 * forward / cfg.steps + forward)
    assert 16.5e6 < c.per_step < 17.5e6


def test_cost_projects_the_table_budget_at_the_suite_seeds(bench, monkeypatch, capsys):
    """``--cost``: seeds x 3 conditions x the table's budget over the measured rate; MinAtar at 10 seeds."""
    seen = []

    def fake_rate(task, algo, n, repeats):
        seen.append((task.id, algo, int(task.budget[algo]), n))
        return bench.Rate(1000.0, 800.0), bench.Rate(5.0, 4.0)

    monkeypatch.setattr(bench, "jax_rate", fake_rate)
    rows = bench.cost_lines(["CartPole-v1", "Breakout-MinAtar"], ["ppo"], 2000, 10, 1)
    assert seen == [("CartPole-v1", "ppo", 2000, 10), ("Breakout-MinAtar", "ppo", 2000, 10)]
    cartpole, breakout = rows
    assert cartpole["seeds"] == 30 and breakout["seeds"] == 10
    assert cartpole["hours"] == pytest.approx(30 * 3 * 100_000 / 1000 / 3600)
    assert breakout["hours"] == pytest.approx(10 * 3 * 500_000 / 1000 / 3600)
    out = capsys.readouterr().out
    assert f"cost: {cartpole['hours'] + breakout['hours']:.1f} CPU h for 2 tasks x ppo" in out


def test_cost_refuses_an_unknown_task(bench, capsys):
    with pytest.raises(SystemExit):
        bench.main(["--cost", "NoSuchTask-v0"])
    assert "unknown task 'NoSuchTask-v0'" in capsys.readouterr().err


def _chunk(root, task, algo, name, seconds, seeds):
    path = root / "runs" / task / algo / "chunks" / f"{name}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f'{{"meta": {{"seconds": {seconds}, "seeds": {list(seeds)}}}}}')


def test_totals_sum_the_chunk_records_per_folder_and_over_them(bench, tmp_path, capsys):
    """``--totals``: per folder and algorithm the chunk records' seconds; the sum over the folders."""
    a, b = tmp_path / "a", tmp_path / "b"
    _chunk(a, "CartPole-v1", "dqn", "none-0000", 1800, range(10))
    _chunk(a, "CartPole-v1", "ppo", "none-0000", 360, range(10))
    _chunk(b, "Breakout-MinAtar", "ppo", "asrn-0000", 3600, range(5))
    (b / "runs" / "Breakout-MinAtar" / "ppo" / "chunks" / "none-0000.json").write_text("not json")
    bench.main(["--totals", str(a), str(b)])
    out = capsys.readouterr().out
    assert "dqn: 1 chunks, 10 runs on 1 task: 1800 s (0.50 h)" in out
    assert "ppo: 1 chunks, 5 runs on 1 task: 3600 s (1.00 h), 1 unreadable records left out" in out
    assert "all 2 folders: 3 chunks, 25 runs: 5760 s (1.60 h)" in out


def test_totals_refuses_a_missing_folder(bench, tmp_path, capsys):
    with pytest.raises(SystemExit):
        bench.main(["--totals", str(tmp_path / "nowhere")])
    assert "no such folder" in capsys.readouterr().err


def test_totals_count_an_sb3_checks_run_records(bench, tmp_path, capsys):
    """An SB3 check's folder: one record per run (``row["seconds"]``), counted as runs, not chunks."""
    for seed, seconds in ((0, 600.0), (1, 300.0)):
        path = tmp_path / "runs" / "Acrobot-v1" / "ppo" / f"seed-{seed:04d}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(f'{{"row": {{"seconds": {seconds}}}}}')
    bench.main(["--totals", str(tmp_path)])
    assert "ppo: 0 chunks, 2 runs on 1 task: 900 s (0.25 h)" in capsys.readouterr().out
