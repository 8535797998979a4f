"""Messages a user can trust: a warning when ASRN's fit adds no noise."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from asrn import ASRN, ASRNBatch, ASRNConfig
from asrn.scheme import NoNoiseWarning


def _feed(scheme, rewards, n=25):
    for i in range(n):
        scheme(0.1 * i, rewards(i))


def test_no_noise_warns_once_at_the_fit_pointing_at_the_caller():
    scheme = ASRN(ASRNConfig(calibration=20, n_bins=2), rng=0)
    with pytest.warns(NoNoiseWarning, match=r"ASRN adds no noise.*S_max = 0") as record:
        _feed(scheme, lambda i: 1.0)  # a constant reward: every S_b = 0
    assert len(record) == 1 and record[0].filename == __file__
    assert np.all(scheme.N == 0)


def test_noise_added_or_uniform_control_does_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error", NoNoiseWarning)
        _feed(ASRN(ASRNConfig(calibration=20, n_bins=2), rng=0), lambda i: float(i % 3) * (i > 9))
        _feed(ASRN(ASRNConfig(calibration=20, n_bins=2, uniform_sigma=0.5), rng=0), lambda i: 1.0)


def test_batch_warns_only_when_no_agent_gets_noise():
    config = ASRNConfig(calibration=20, n_bins=2)
    with pytest.warns(NoNoiseWarning):
        batch = ASRNBatch(3, config, np.random.default_rng(0))
        for i in range(25):
            batch(np.full(3, 0.1 * i), np.ones(3))
    with warnings.catch_warnings():
        warnings.simplefilter("error", NoNoiseWarning)
        batch = ASRNBatch(2, config, np.random.default_rng(0))
        for i in range(25):
            batch(np.full(2, 0.1 * i), np.array([1.0, float(i % 3) * (i > 9)]))  # the second agent's spread differs


def test_sweep_summary_line_says_what_was_resumed():
    from pathlib import Path

    from asrn.sweep.runner import SweepSummary, summary_line

    table = Path("results.csv")
    resumed = summary_line(SweepSummary(6, 6, 0, 0, 0.2, table))
    assert "6 already finished, 0 run (resumed: nothing left to run)" in resumed and "nan" not in resumed
    partly = summary_line(SweepSummary(6, 5, 1, 0, 2.0, table))
    assert "5 already finished, 1 run (resumed; 0.50/s)" in partly
    fresh = summary_line(SweepSummary(3, 0, 3, 1, 1.5, table))
    assert "0 already finished, 3 run (2.00/s), 1 failed" in fresh


def test_no_power_sentence_below_three_seeds_and_seed_plural():
    from asrn.experiments.consultant.report import detectable, summary_lines

    one = {"none": {"n_seeds": 1, "scores": [0.5]}, "asrn": {"n_seeds": 1, "scores": [0.9]}}
    text = detectable(one)["sentence"]
    assert "power" in text and "80%" not in text and "1 seed per variant" in text
    three = {v: {"n_seeds": 3, "scores": [0.5, 0.7, 0.9]} for v in ("none", "asrn")}
    assert "80% power" in detectable(three)["sentence"]
    summary = {
        "experiment": "x",
        "variants": {
            "asrn": {
                "n_seeds": 1, "successes": 1, "success_fraction": {"value": 1.0, "low": 0.2, "high": 1.0},
                "score_iqm": {"value": 0.9, "low": 0.9, "high": 0.9},
                "td_boring_final_mean": 1.0, "td_interesting_final_mean": 1.0,
            }
        },
        "detectable": detectable(one),
    }  # fmt: skip
    assert summary_lines(summary)[0] == "x, 1 seed per variant"


def test_demo_smoke_says_it_is_smoke(capsys):
    from asrn.cli import main

    assert main(["demo", "--smoke"]) == 0
    out = capsys.readouterr().out
    assert "smoke run" in out and "mean nothing" in out
    assert main(["demo", "--agents", "20", "--pulls", "300"]) == 0
    assert "smoke" not in capsys.readouterr().out


def test_drive_run_without_finite_scores_says_why():
    from asrn.experiments.drive.cli import score_warnings
    from asrn.experiments.drive.config import DriveConfig

    config = DriveConfig()
    short = {"eval_mean_seconds": float("nan"), "final_metric": float("nan"), "steps": 800, "episodes": 12}
    text = " ".join(score_warnings(short, config))
    assert "eval_mean_seconds is NaN" in text and f"--steps >= {config.eval_every}" in text
    assert "final_metric is NaN" in text and "12 training episodes" in text
    assert score_warnings({**short, "eval_mean_seconds": 30.0, "final_metric": 40.0}, config) == []
