"""The drive's results always describe the settings asked for: a finished run (or a checkpoint)
of other settings is refused, or discarded with ``--force``; in a sweep the table shows the steps
trained, and the runs live inside the sweep's directory."""

from __future__ import annotations

import json
import os
from dataclasses import asdict, replace

import pytest

from asrn.experiments.drive import SMOKE, DriveParams, run_seed


def _finished(tmp_path, variant="none", seed=0, config=SMOKE):
    """A run folder as a finished run of ``config`` leaves it (no training: the files alone)."""
    run_dir = tmp_path / "runs" / f"{variant}_s{seed}"
    run_dir.mkdir(parents=True)
    done = {"variant": variant, "seed": seed, "steps": config.steps, "episodes": 0, "finished": True}
    done["config"] = asdict(config)
    (run_dir / "done.json").write_text(json.dumps(done))
    return done


def test_a_finished_run_of_other_settings_is_refused(tmp_path):
    done = _finished(tmp_path)
    with pytest.raises(ValueError, match=r"steps 80, asked for 160.*--force"):
        run_seed("none", 0, out_dir=tmp_path, config=replace(SMOKE, steps=160), progress=False)
    with pytest.raises(ValueError, match=r"duration 20, asked for 30"):
        run_seed("none", 0, out_dir=tmp_path, config=replace(SMOKE, duration=30), progress=False)
    # The same settings: the finished run is the answer.
    assert run_seed("none", 0, out_dir=tmp_path, config=SMOKE, progress=False) == done
    # A setting that does not enter this variant's run (the noise of the other variants) is no change.
    same = replace(SMOKE, matched_sigma=0.3, uniform_sigma=0.5, noise_timing="store", n_bins=4)
    assert run_seed("none", 0, out_dir=tmp_path, config=same, progress=False) == done


def test_a_setting_added_later_counts_at_its_default(tmp_path):
    config = asdict(SMOKE)
    del config["torch_threads"]  # a done.json written before the field existed
    done = _finished(tmp_path)
    done["config"] = config
    (tmp_path / "runs/none_s0/done.json").write_text(json.dumps(done))
    assert run_seed("none", 0, out_dir=tmp_path, config=SMOKE, progress=False) == done
    with pytest.raises(ValueError, match="torch_threads 1, asked for 2"):
        run_seed("none", 0, out_dir=tmp_path, config=replace(SMOKE, torch_threads=2), progress=False)


def test_a_checkpoint_of_other_settings_is_refused_before_it_is_loaded(tmp_path):
    ckpt = tmp_path / "runs" / "asrn_s0" / "checkpoint"
    ckpt.mkdir(parents=True)
    state = {"model": "model-000000040.zip", "replay": "replay-000000040.npz", "num_timesteps": 40}
    (ckpt / "state.json").write_text(json.dumps({**state, "config": asdict(SMOKE)}))
    with pytest.raises(ValueError, match=r"checkpoint.*n_bins 10, asked for 4"):
        run_seed("asrn", 0, out_dir=tmp_path, config=replace(SMOKE, n_bins=4), progress=False)


def test_the_command_refuses_a_stale_run_and_leaves_it(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("highway_env")
    from asrn.cli import main

    done = _finished(tmp_path)
    argv = ["drive", "--smoke", "--steps", "160", "--variant", "none", "--out", str(tmp_path), "--no-progress"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "steps 80, asked for 160" in err and "--force" in err and err.count("\n") == 1
    assert json.loads((tmp_path / "runs/none_s0/done.json").read_text()) == done
    assert not (tmp_path / "summary.json").exists()


@pytest.mark.deep
@pytest.mark.slow
def test_force_discards_a_stale_run_and_trains_it_afresh(tmp_path):
    pytest.importorskip("highway_env")
    from asrn.cli import main

    _finished(tmp_path, config=replace(SMOKE, steps=40))
    (tmp_path / "runs/none_s0/episodes.csv").write_text("variant,seed,episode,steps,seconds,crashed,return\n")
    argv = ["drive", "--smoke", "--variant", "none", "--out", str(tmp_path), "--no-progress", "--force"]
    assert main(argv) == 0
    done = json.loads((tmp_path / "runs/none_s0/done.json").read_text())
    assert done["steps"] == 80 and done["config"]["steps"] == 80
    # --force again: the run has the settings asked for, so it is kept, not trained again.
    assert main(argv) == 0
    assert json.loads((tmp_path / "runs/none_s0/done.json").read_text()) == done


def test_a_sweep_keeps_its_runs_inside_its_directory():
    assert DriveParams().out_dir == ""
    for outside in ("/tmp/runs", "../runs", "a/../../b", "~/runs"):
        with pytest.raises(ValueError, match="out_dir.*inside the sweep"):
            DriveParams(out_dir=outside)
    assert DriveParams(out_dir="drive/runs").out_dir == "drive/runs"


@pytest.mark.deep
@pytest.mark.slow
def test_a_drive_sweep_writes_only_inside_its_directory_and_shows_the_steps(tmp_path, monkeypatch):
    pytest.importorskip("highway_env")
    from asrn.cli import main
    from asrn.sweep import read_results, run_sweep

    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    tiny = dict(steps=20, duration=5, learning_starts=5, buffer_size=50, batch_size=4, checkpoint_every=10)
    tiny.update(eval_every=10, eval_episodes=1, net_width=8, net_depth=1)
    spec = {"experiment": "drive", "seeds": {"start": 0, "count": 1}, "params": tiny, "grid": {"variant": ["none"]}}
    summary = run_sweep(spec, tmp_path / "sweep", workers=1, progress=False)
    assert summary.ok, (tmp_path / "sweep" / "results.csv").read_text()
    assert os.listdir(cwd) == []  # nothing under ./runs/drive, nor anywhere else outside the sweep
    rows, _ = read_results(tmp_path / "sweep")
    assert [r["trained_steps"] for r in rows] == [20]
    (done,) = (tmp_path / "sweep" / "runs").glob("none_s*/done.json")
    assert json.loads(done.read_text())["steps"] == 20
    # The sweep's directory is a drive directory: its report reads the runs there.
    assert main(["drive", "--report-only", "--out", str(tmp_path / "sweep")]) == 0
    assert (tmp_path / "sweep" / "summary.json").is_file()
    # Or a report folder of its own gathers the runs of several sweeps.
    report = ["drive", "--report-only", "--out", str(tmp_path / "report"), "--runs-from", str(tmp_path / "sweep")]
    assert main(report) == 0
    assert json.loads((tmp_path / "report" / "summary.json").read_text())["variants"]["none"]["n_seeds"] == 1
    twice = [*report, str(tmp_path / "sweep")]
    assert main(twice) == 2  # the same run found twice
