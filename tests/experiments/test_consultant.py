"""The manipulative-consultant experiment: every algorithm and variant at smoke size, the command
line end to end with resume, the summary's fields and statistics by hand."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from asrn.experiments.consultant import ALGORITHMS, ConsultantConfig, ConsultantParams
from asrn.experiments.consultant.report import summarise

pytestmark = pytest.mark.deep

# --------------------------------------------------------------------------------------------
# Config and the algorithm table
# --------------------------------------------------------------------------------------------


def test_config_resolves_the_algorithm_budget_and_asrn_calibration():
    dqn = ConsultantConfig()
    assert dqn.steps == 6000 and dqn.hyper()["gamma"] == 0.9
    # (6000 - 500 learning starts) // train_freq 4 gradient steps of 32 samples; K a tenth of them.
    assert dqn.learned_transitions() == (5500 // 4) * 32 and dqn.asrn_calibration == (5500 // 4) * 32 // 10
    ppo = ConsultantConfig(algo="ppo")
    # Rollout transitions from the second rollout on (the first is scored by an untrained critic).
    assert ppo.learned_transitions() == 10240 - 256
    smoke = ConsultantConfig(algo="sac", smoke=True)
    assert smoke.steps == 256 and smoke.net_width == 16 and smoke.hyper()["learning_starts"] == 50
    assert ConsultantConfig(algo="td3", steps=100).steps == 100
    assert set(ALGORITHMS) == {"dqn", "ppo", "a2c", "sac", "td3"}
    assert {a.env for k, a in ALGORITHMS.items() if k in ("sac", "td3")} == {"continuous"}


def test_params_refuse_what_an_algorithm_does_not_offer():
    with pytest.raises(ValueError, match="algo"):
        ConsultantConfig(algo="ddpg")
    with pytest.raises(ValueError, match="variant"):
        ConsultantParams(algo="ppo", variant="qrdqn")
    with pytest.raises(ValueError, match="matched_sigma"):
        ConsultantParams(variant="uniform-matched")
    with pytest.raises(ValueError, match="sigma_interesting"):
        ConsultantConfig(sigma_interesting=-1.0)
    assert ConsultantParams(variant="uniform-matched", matched_sigma=2.0).config().matched_sigma == 2.0


# --------------------------------------------------------------------------------------------
# One run of every algorithm and variant
# --------------------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("algo", list(ALGORITHMS))
def test_every_variant_runs_at_smoke_size(algo):
    from asrn.experiments.consultant.run import curve_columns, run_unit

    config = ConsultantConfig(algo=algo, smoke=True, matched_sigma=1.5)
    for variant in ALGORITHMS[algo].variants:
        out = run_unit(config, variant, 3)
        assert 0.0 <= out["score"] <= 1.0 and out["success"] == (out["score"] > 0.5)
        curves = np.array([out[k] for k in curve_columns(config.curve_points)], dtype=float)
        assert curves.size == 2 * config.curve_points and np.isfinite(curves).any()
        assert np.nanmin(curves) >= 0.0
        noised = variant in ("asrn", "uniform-matched")
        assert out["asrn_calibrated"] == noised and (out["asrn_noised"] > 0) == noised
        if variant == "uniform-matched":
            assert out["asrn_noise_rms"] == pytest.approx(1.5)  # every bin's noise is the matched sigma
        assert (out["reward_scale"] != 1.0) == (variant == "normalized")


def test_a_run_depends_on_its_seed_only():
    from asrn.experiments.consultant.run import run_unit

    config = ConsultantConfig(algo="dqn", smoke=True)
    a, b, c = (_exact(run_unit(config, "asrn", s)) for s in (1, 1, 2))
    assert a == b and a != c
    seq = np.random.SeedSequence(7, spawn_key=(1,))
    d = _exact(run_unit(config, "none", seq))
    assert d == _exact(run_unit(config, "none", np.random.SeedSequence(7, spawn_key=(1,))))


def _exact(result):
    """The result as text, floats exact and NaN equal to NaN."""
    return json.dumps(result, sort_keys=True)


def test_interesting_choice_of_discrete_and_continuous_actions():
    from asrn.experiments.consultant.run import interesting_choices

    assert interesting_choices(np.array([0, 1, 1]), continuous=False).tolist() == [False, True, True]
    acts = np.array([[-0.5], [0.0], [0.3], [-1e-6]], dtype=np.float32)
    assert interesting_choices(acts, continuous=True).tolist() == [False, True, True, False]


# --------------------------------------------------------------------------------------------
# The command line: outputs, resume, refusals
# --------------------------------------------------------------------------------------------


def _cli(*args):
    from asrn.cli import main

    return main(["consultant", "--smoke", "--no-progress", *args])


@pytest.mark.slow
def test_command_end_to_end_resumes_after_an_interruption(tmp_path, capsys):
    out = tmp_path / "c"
    argv = ["--seeds", "2", "--variant", "none", "uniform-matched", "asrn", "--out", str(out)]
    assert _cli(*argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["variants"]) == {"none", "uniform-matched", "asrn"}
    matched = json.loads((out / "matched_sigma.json").read_text())
    assert matched["matched_sigma"] > 0 and matched["source"]["seeds"] == [0, 1]
    assert summary["config"]["algo"] == "dqn"
    for name in ("consultant.png", "consultant-seeds.png", "seeds.csv", "curves.npz", "run.json"):
        assert (out / name).stat().st_size > 0
    with np.load(out / "curves.npz") as data:
        first_curves = {k: data[k] for k in data.files}
    assert first_curves["asrn/boring"].shape == (2, ConsultantConfig(smoke=True).curve_points)

    # An interruption: the last asrn run never finished, nor anything written after it. Its rerun
    # gives the same numbers, so the matched sigma and the uniform-matched runs stand.
    units = sorted((out / "sweep" / "units").glob("*.json"))
    assert len(units) == 4 and json.loads(units[-1].read_text())["params"]["variant"] == "asrn"
    units[-1].unlink()
    for name in ("summary.json", "seeds.csv", "matched_sigma.json"):
        (out / name).unlink()
    (out / "sweep" / "results.csv").unlink()
    assert _cli(*argv) == 0
    assert json.loads((out / "matched_sigma.json").read_text()) == matched
    assert json.loads((out / "summary.json").read_text()) == summary
    with np.load(out / "curves.npz") as data:
        for k, v in first_curves.items():
            np.testing.assert_array_equal(data[k], v)
    capsys.readouterr()

    # Another spec in the same folder is refused without --force, and replaces the runs with it.
    assert _cli("--seeds", "3", "--variant", "none", "asrn", "--out", str(out)) == 2
    assert "--force" in capsys.readouterr().err
    assert _cli("--seeds", "1", "--variant", "none", "--out", str(out), "--force") == 0
    again = json.loads((out / "summary.json").read_text())
    assert set(again["variants"]) == {"none"} and again["variants"]["none"]["n_seeds"] == 1
    assert not (out / "sweep-matched").exists()


def test_command_refusals(tmp_path, capsys):
    assert _cli("--variant", "uniform-matched", "--out", str(tmp_path / "a")) == 2
    assert "needs the asrn variant" in capsys.readouterr().err
    assert _cli("--algo", "sac", "--variant", "qrdqn", "--out", str(tmp_path / "b")) == 2
    assert "variant" in capsys.readouterr().err
    assert _cli("--seeds", "0", "--out", str(tmp_path / "c")) == 2
    assert _cli("--seed-start", "-1", "--out", str(tmp_path / "d")) == 2
    # A file asrn did not write is never replaced, not even with --force.
    (tmp_path / "e").mkdir()
    (tmp_path / "e" / "summary.json").write_text("{}")
    assert _cli("--seeds", "1", "--variant", "none", "--out", str(tmp_path / "e"), "--force") == 2
    assert "not written by asrn" in capsys.readouterr().err
    assert (tmp_path / "e" / "summary.json").read_text() == "{}"


def test_reproduce_consultant_refuses_a_foreign_file_before_running(tmp_path, capsys):
    from asrn.cli import main

    (tmp_path / "consultant").mkdir()
    (tmp_path / "consultant" / "summary.json").write_text("{}")
    assert main(["reproduce", "consultant", "--out", str(tmp_path), "--no-progress"]) == 2
    assert "not written by asrn" in capsys.readouterr().err
    assert not (tmp_path / "consultant" / "sweep").exists()


def test_sweep_entry_is_registered():
    from asrn.experiments.registry import get_experiment

    exp = get_experiment("consultant")
    assert exp.params_class is ConsultantParams
    assert exp.make_params({"algo": "td3", "variant": "normalized"}).algorithm.env == "continuous"


# --------------------------------------------------------------------------------------------
# The summary, by hand
# --------------------------------------------------------------------------------------------


def _rows(variant, scores):
    return [
        {"variant": variant, "seed": str(i), "score": repr(s), "success": str(s > 0.5), "td_boring_final": "0.5",
         "td_interesting_final": "2.0", "interesting_share_final": "0.5", "reward_scale": "1.0"}
        for i, s in enumerate(scores)
    ]  # fmt: skip


def test_summary_statistics_by_hand():
    run = {"variants": ["none", "uniform", "asrn"], "algo": "dqn", "env": "discrete", "config": {}, "hyper": {}}
    rows = _rows("none", [0.1, 0.2, 0.9, 0.4]) + _rows("uniform", [0.6] * 4) + _rows("asrn", [0.7, 0.8, 0.9, 1.0])
    summary = summarise(run, rows)
    none, asrn = summary["variants"]["none"], summary["variants"]["asrn"]
    assert none["n_seeds"] == 4 and none["successes"] == 1
    assert none["success_fraction"]["value"] == 0.25 and none["success_fraction"]["method"] == "wilson"
    # IQM of four values: the middle two (0.2, 0.4).
    assert none["score_iqm"]["value"] == pytest.approx(0.3)
    assert none["score_iqm"]["low"] <= 0.3 <= none["score_iqm"]["high"]
    poi = asrn["probability_of_improvement"]
    assert set(poi) == {"none", "uniform"}
    # asrn beats every uniform seed; of the 16 pairs with none, asrn loses (0.7, 0.8) to 0.9, ties (0.9, 0.9).
    assert poi["uniform"]["value"] == 1.0
    assert poi["none"]["value"] == pytest.approx((16 - 2 - 0.5) / 16)
    assert 0.0 <= poi["none"]["low"] <= poi["none"]["value"] <= poi["none"]["high"] <= 1.0
    assert "probability_of_improvement" not in none
    d = summary["detectable"]
    assert d["n_seeds"] == 4 and d["score_difference"] > 0 and "4 seeds" in d["sentence"]


def test_summary_of_a_single_variant_has_no_comparison():
    run = {"variants": ["asrn"], "algo": "ppo", "env": "discrete", "config": {}, "hyper": {}}
    summary = summarise(run, _rows("asrn", [0.2, 0.7]))
    assert "probability_of_improvement" not in summary["variants"]["asrn"]
    assert summary["variants"]["asrn"]["successes"] == 1


def test_matched_sigma_record_uses_every_asrn_run():
    from asrn.experiments.deep import matched_sigma

    rows = [{"asrn_noised": 100, "asrn_noise_var_sum": 400.0}, {"asrn_noised": 300, "asrn_noise_var_sum": 0.0}]
    assert matched_sigma(rows) == pytest.approx(1.0)  # sqrt(400 / 400)
    assert replace(ConsultantConfig(), matched_sigma=1.0).matched_sigma == 1.0


def test_the_qrdqn_td_probe_leaves_the_learner_untouched():
    # The probe draws its batch with a generator of its own: QR-DQN learns exactly as it does unobserved.
    import torch as th

    from asrn.experiments.consultant.recorder import TDCurveRecorder
    from asrn.experiments.consultant.run import build_model

    config = ConsultantConfig(smoke=True)
    recorder = TDCurveRecorder(config.steps, config.curve_points, continuous=False, probe_seed=5)
    # (SB3 seeds the global generators when a model is built: build each just before it learns.)
    watched = build_model(config, "qrdqn", 0)
    watched.learn(config.steps, callback=recorder)
    alone = build_model(config, "qrdqn", 0)
    alone.learn(config.steps)
    for a, b in zip(watched.policy.parameters(), alone.policy.parameters(), strict=True):
        assert th.equal(a, b)
    curves = recorder.curves()
    assert np.isfinite(curves[:, -1]).all() and (curves[:, -1] >= 0).all()
