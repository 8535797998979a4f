"""The driving experiment: its measures by hand, a smoke run with resume, checkpoint safety."""

from __future__ import annotations

import csv
import json
from dataclasses import replace

import numpy as np
import pytest

from asrn.experiments.drive import BOX, LAST_EPISODES, SMOKE, eval_mean_seconds, metric_curve


def test_drive_metric_by_hand():
    assert metric_curve(np.ones(LAST_EPISODES + BOX - 2)).size == 0
    seconds = np.zeros(60)
    seconds[30] = 30.0  # one long drive: the max over the last 20 is 30 for episodes 30..49
    curve = metric_curve(seconds)
    assert curve.size == 60 - 19 - 29
    longest = np.array([seconds[max(0, i - 19) : i + 1].max() for i in range(19, 60)])
    np.testing.assert_allclose(curve, np.convolve(longest, np.ones(30) / 30, mode="valid"))
    # The last box covers episodes 30..59, of which 30..49 have a longest drive of 30 s.
    assert curve[-1] == pytest.approx(30.0 * 20 / 30)


def test_eval_mean_seconds_uses_the_last_three_evaluations():
    rows = [{"step": s, "seconds": float(s // 1000 + k)} for s in (1000, 2000, 3000, 4000) for k in range(2)]
    # evaluations at 2000, 3000, 4000: seconds (2, 3), (3, 4), (4, 5) -> mean 3.5
    assert eval_mean_seconds(rows) == pytest.approx(3.5)
    assert np.isnan(eval_mean_seconds([]))


def test_drive_config_refuses_bad_values():
    from asrn.experiments.drive import DriveConfig, run_seed

    with pytest.raises(ValueError, match="steps"):
        DriveConfig(steps=1e3)
    with pytest.raises(ValueError, match="eval_episodes"):
        DriveConfig(eval_episodes=0)
    with pytest.raises(ValueError, match="matched_sigma > 0"):
        run_seed("uniform-matched", 0, config=SMOKE)
    with pytest.raises(ValueError, match="seed"):
        run_seed("none", 2**63, config=SMOKE)


def test_sb3_seed_is_derived_through_seedsequence():
    from asrn.experiments.deep import sb3_seed

    assert sb3_seed(0) == sb3_seed(0) and sb3_seed(0) != sb3_seed(1)
    assert 0 <= sb3_seed(2**63 - 1) < 2**31
    with pytest.raises(ValueError, match="seed"):
        sb3_seed(-1)


def test_drive_run_is_locked_while_another_process_trains_it(tmp_path, capsys):
    from asrn._io import LOCK_NAME, DirLock
    from asrn.experiments.drive import RunLocked, run_seed

    run_dir = tmp_path / "runs" / "none_s0"
    run_dir.mkdir(parents=True)
    with DirLock(run_dir, command="asrn drive none seed 0"):  # the one lock of every command
        with pytest.raises(RunLocked, match="being trained.*asrn drive none seed 0"):
            run_seed("none", 0, out_dir=tmp_path, config=SMOKE, progress=False)
        assert (run_dir / LOCK_NAME).exists()
    # The same lock keeps a second drive command out of a folder a first one writes.
    from asrn.cli import main

    with DirLock(tmp_path, command="asrn drive"):
        assert main(["drive", "--report-only", "--out", str(tmp_path)]) == 2
    assert "is in use by asrn drive" in capsys.readouterr().err


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.deep
def test_drive_smoke_end_to_end_with_resume(tmp_path, capsys):
    pytest.importorskip("highway_env")
    from asrn.cli import main
    from asrn.experiments.drive import run_seed

    # An interrupted run: stopped after 40 of 80 steps, with a checkpoint.
    part = run_seed("asrn", 0, out_dir=tmp_path, config=SMOKE, progress=False, stop_after=40)
    assert not part["finished"] and part["steps"] == 40
    state = json.loads((tmp_path / "runs/asrn_s0/checkpoint/state.json").read_text())
    assert state["num_timesteps"] == 40 and state["replay"].endswith(".npz")
    first_episodes = state["episodes"]
    # The command resumes it (40 more steps, not 80) and runs the other variant from scratch.
    argv = ["drive", "--smoke", "--variant", "asrn", "normalized", "--seeds", "1", "--out", str(tmp_path)]
    assert main([*argv, "--no-progress"]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]  # the command says where it wrote
    assert last == (
        f"asrn drive: wrote episodes.csv, evaluations.csv, summary.json, summary.md, drive.png, drive-seeds.png "
        f"in {tmp_path}; the runs in {tmp_path / 'runs'}/"
    )
    done = json.loads((tmp_path / "runs/asrn_s0/done.json").read_text())
    assert done["steps"] == SMOKE.steps and done["finished"] and done["asrn_noised"] > 0
    rows = _rows(tmp_path / "episodes.csv")
    assert list(rows[0]) == ["variant", "seed", "episode", "steps", "seconds", "crashed", "return"]
    asrn_rows = [r for r in rows if r["variant"] == "asrn"]
    assert [int(r["steps"]) for r in asrn_rows[: len(first_episodes)]] == [e["steps"] for e in first_episodes]
    assert sum(int(r["steps"]) for r in asrn_rows) <= SMOKE.steps
    evals = _rows(tmp_path / "evaluations.csv")
    assert list(evals[0]) == ["variant", "seed", "step", "episode", "seconds", "crashed", "return"]
    assert {int(r["step"]) for r in evals} == {40, 80}
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary["variants"]) == {"asrn", "normalized"}
    assert set(summary["variants"]["asrn"]["probability_of_improvement"]) == {"normalized"}
    assert summary["matched_sigma"]["source_runs"] == ["runs/asrn_s0"] and summary["matched_sigma"]["sigma"] > 0
    assert (tmp_path / "drive.png").stat().st_size > 0 and (tmp_path / "drive-seeds.png").stat().st_size > 0
    table = (tmp_path / "summary.md").read_text().splitlines()
    assert [line.split(" | ")[0] for line in table[2:4]] == ["| normalized", "| asrn"]
    poi = summary["variants"]["asrn"]["probability_of_improvement"]["normalized"]
    assert table[2].endswith(f"| {poi['value']:.2f} [{poi['low']:.2f}, {poi['high']:.2f}] |")
    assert f"{summary['matched_sigma']['sigma']:.4f}" in table[-1]
    assert not (tmp_path / "runs/asrn_s0/checkpoint").exists()
    assert run_seed("asrn", 0, out_dir=tmp_path, config=SMOKE, progress=False) == done  # not run again


@pytest.mark.deep
def test_a_resumed_run_noises_as_many_rewards_as_an_uninterrupted_one(tmp_path):
    pytest.importorskip("highway_env")
    from asrn.experiments.drive import run_seed

    cfg = replace(SMOKE, matched_sigma=0.3)
    whole = run_seed("uniform-matched", 3, out_dir=tmp_path / "a", config=cfg, progress=False)
    run_seed("uniform-matched", 3, out_dir=tmp_path / "b", config=cfg, progress=False, stop_after=40)
    resumed = run_seed("uniform-matched", 3, out_dir=tmp_path / "b", config=cfg, progress=False)
    assert whole["asrn_noise_rms"] == pytest.approx(0.3)
    assert _rows(tmp_path / "a/runs/uniform-matched_s3/evaluations.csv")[-1]["step"] == "80"
    # The episode cut by the interruption is lost and the environment reseeded, so the trajectories
    # part; the learner's updates, and so the noised rewards, are counted alike.
    assert resumed["asrn_noised"] == whole["asrn_noised"] > 0
    assert resumed["steps"] == whole["steps"] == cfg.steps


@pytest.mark.deep
def test_checkpoint_names_outside_the_run_are_refused(tmp_path):
    pytest.importorskip("highway_env")
    from asrn.experiments.drive import run_seed

    run_seed("none", 0, out_dir=tmp_path, config=SMOKE, progress=False, stop_after=40)
    state_file = tmp_path / "runs/none_s0/checkpoint/state.json"
    state = json.loads(state_file.read_text())
    for bad in ("/etc/passwd", "../../x.zip", "model-000000040.pkl"):
        state_file.write_text(json.dumps({**state, "model": bad}))
        with pytest.raises(ValueError, match="unexpected model file"):
            run_seed("none", 0, out_dir=tmp_path, config=SMOKE, progress=False)
    state_file.write_text(json.dumps({**state, "replay": "replay-000000040.pkl"}))
    with pytest.raises(ValueError, match="unexpected replay file"):
        run_seed("none", 0, out_dir=tmp_path, config=SMOKE, progress=False)


@pytest.mark.deep
def test_replay_npz_round_trip_and_shape_check(tmp_path):
    from gymnasium import spaces
    from stable_baselines3.common.buffers import ReplayBuffer

    from asrn.experiments.drive import load_replay_npz, save_replay_npz

    obs, act = spaces.Box(-1, 1, (3,)), spaces.Discrete(2)
    buf = ReplayBuffer(8, obs, act)
    for k in range(5):
        buf.add(np.full(3, k), np.full(3, k + 1), np.array([k % 2]), np.array([k * 1.5]), np.array([0.0]), [{}])
    save_replay_npz(buf, tmp_path / "r.npz")
    other = ReplayBuffer(8, obs, act)
    load_replay_npz(other, tmp_path / "r.npz")
    assert other.pos == 5 and not other.full
    np.testing.assert_array_equal(other.rewards, buf.rewards)
    np.testing.assert_array_equal(other.observations, buf.observations)
    with pytest.raises(ValueError, match="shape"):
        load_replay_npz(ReplayBuffer(4, obs, act), tmp_path / "r.npz")


@pytest.mark.deep
def test_a_foreign_report_file_is_refused_before_training(tmp_path):
    from asrn.cli import main

    (tmp_path / "summary.json").write_text("mine")
    assert main(["drive", "--smoke", "--variant", "none", "--out", str(tmp_path), "--no-progress"]) == 2
    assert not (tmp_path / "runs" / "none_s0").exists() and (tmp_path / "summary.json").read_text() == "mine"
