"""The consultant on the JAX engine (asrn.experiments.consultant_jax): ``asrn consultant --engine
jax``, its chunks and resume, the sweep entry and the dose-response study (asrn.experiments.
dose_response), first against a small fake engine (numbers that depend on the seed and the
condition alone, so that every file can be checked against the table), then, at smoke size,
against the real agents."""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("jax")

from asrn._io import OutputDir, UsageError  # noqa: E402
from asrn.experiments.consultant_jax import engine as engine_module  # noqa: E402
from asrn.experiments.consultant_jax.config import Condition, JaxConsultantConfig, check_variants  # noqa: E402
from asrn.experiments.consultant_jax.experiment import run_consultant_jax  # noqa: E402
from asrn.experiments.consultant_jax.sweep import JaxConsultantParams, run_consultant_jax_unit  # noqa: E402
from asrn.experiments.dose_response import config as dose_config  # noqa: E402
from asrn.experiments.dose_response import crosscheck, report  # noqa: E402
from asrn.experiments.dose_response.run import run_dose_response  # noqa: E402
from asrn.stats import iqm, wilson_interval  # noqa: E402

POINTS = 8


class FakeProgram:
    """Scores from the seed and the condition's numbers: asrn adds 2 * c of noise RMS per run."""

    def __init__(self, engine: FakeEngine, batch: int):
        self.engine, self.batch = engine, batch

    def run(self, seeds, noise):
        self.engine.calls += 1
        if self.engine.fail_at is not None and self.engine.calls >= self.engine.fail_at:
            raise KeyboardInterrupt  # a kill in the middle of the run
        assert len(seeds) == len(noise) == self.batch
        out = {k: [] for k in ("score", "td_boring", "td_interesting", "interesting_share")}
        noised, var = [], []
        by_action = []
        for s, (a, u, w, inverted, marked) in zip(seeds, noise, strict=True):
            rng = np.random.default_rng([int(s), 7])
            base = rng.uniform(0.1, 0.9)
            out["score"].append(round(float(np.clip(base + 0.1 * a - 0.05 * u - w + 0.2 * marked, 0, 1)), 3))
            out["td_boring"].append(rng.random(POINTS))
            out["td_interesting"].append(rng.random(POINTS) * 10 * (1 + a))
            out["interesting_share"].append(base)
            # inverted puts 0.8 of asrn's RMS; marked noises only the boring half of the samples
            n = (50 if marked else 100) if (a or u or w) else 0
            noised.append(n)
            v = n * (2.0 * a * (0.8 if inverted else 1.0) + u + w) ** 2
            var.append(v)
            by_action.append([v, 0.0] if marked else [v / 2, v / 2])
        res = {k: np.array(v, dtype=np.float64) for k, v in out.items()}
        res["noise_sq_by_action"] = np.array(by_action, dtype=np.float64)
        res["learned_by_action"] = np.full((len(seeds), 2), 60, dtype=np.int64)
        res["asrn_noised"] = np.array(noised)
        res["asrn_noise_var_sum"] = np.array(var, dtype=np.float64)
        res["asrn_calibrated"] = res["asrn_noised"] > 0
        return res


class FakeEngine:
    def __init__(self, fail_at: int | None = None):
        self.calls, self.fail_at, self.programs = 0, fail_at, 0

    def describe(self, config):
        return {"engine": "fake", "agent_class": "fake.Agent", "agent": {"learning_rate": 1e-3, "steps": config.steps},
                "scheme": {"calibration": 10, "n_bins": config.n_bins}}  # fmt: skip

    def program(self, config, batch):
        self.programs += 1
        return FakeProgram(self, batch)

    def code_files(self, config):
        return {"fake.engine": "f" * 64}


def _config(**kw):
    return JaxConsultantConfig(**{"smoke": True, "chunk": 2, **kw})


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


VARIANTS = ["none", "uniform", "uniform-matched", "asrn"]


# --------------------------------------------------------------------------------------------
# The consultant on the fake engine
# --------------------------------------------------------------------------------------------


def test_the_run_writes_the_sb3_engines_files_and_records_every_setting(tmp_path, capsys):
    engine = FakeEngine()
    summary = run_consultant_jax(tmp_path, _config(), VARIANTS, seeds=5, engine=engine, progress=False)
    for name in ("run.json", "seeds.csv", "curves.npz", "summary.json", "consultant.png", "consultant-seeds.png",
                 "matched_sigma.json", "jax/manifest.json"):  # fmt: skip
        assert (tmp_path / name).is_file(), name
    rows = _rows(tmp_path / "seeds.csv")
    sb3_columns = ["seed", "variant", "score", "success", "n_success", "n_runs", "td_boring_final",
                   "td_interesting_final", "interesting_share_final", "asrn_calibrated", "asrn_noised",
                   "asrn_noise_var_sum", "asrn_noise_rms", "reward_scale"]  # fmt: skip
    assert list(rows[0])[: len(sb3_columns)] == sb3_columns
    assert [(r["variant"], int(r["seed"])) for r in rows] == [(v, s) for v in VARIANTS for s in range(5)]
    # 5 seeds in chunks of 2 (the last one of 1, not padded): 3 chunks of phase 0, 3 of phase 1, four
    # shapes (3 and 1 conditions, 2 and 1 seeds).
    assert engine.calls == 6 and engine.programs == 4
    assert sorted(p.name for p in (tmp_path / "jax" / "chunks").glob("*.json")) == [
        f"p{p}-{k:04d}.json" for p in (0, 1) for k in range(3)
    ]
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["engine"] == "jax" and run["config"]["chunk"] == 2 and run["hyper"]["learning_rate"] == 1e-3
    assert run["jax"]["scheme"]["n_bins"] == 10 and run["matched_sigma"] == pytest.approx(2.0)
    with np.load(tmp_path / "curves.npz") as z:
        assert z["asrn/boring"].shape == (5, POINTS) and list(z["none/seeds"]) == list(range(5))
    assert summary["engine"] == "jax" and set(summary["variants"]) == set(VARIANTS)
    assert "compiling the JAX DQN for 6 runs at once" in capsys.readouterr().err


def test_uniform_matched_takes_its_sigma_from_the_asrn_rows_and_records_its_source(tmp_path):
    run_consultant_jax(tmp_path, _config(), VARIANTS, seeds=3, engine=FakeEngine(), progress=False)
    rows = _rows(tmp_path / "seeds.csv")
    asrn = [r for r in rows if r["variant"] == "asrn"]
    expected = math.sqrt(sum(float(r["asrn_noise_var_sum"]) for r in asrn) / sum(int(r["asrn_noised"]) for r in asrn))
    record = json.loads((tmp_path / "matched_sigma.json").read_text())
    assert record["matched_sigma"] == pytest.approx(expected) == pytest.approx(2.0)
    assert record["source"]["seeds"] == [0, 1, 2] and record["source"]["variant"] == "asrn"
    matched = [r for r in rows if r["variant"] == "uniform-matched"]
    assert all(float(r["noise_uniform_sigma"]) == pytest.approx(expected, rel=1e-6) for r in matched)
    assert all(float(r["noise_always_sigma"]) == pytest.approx(0.1) for r in rows if r["variant"] == "uniform")


def test_a_killed_run_resumes_computing_only_the_missing_chunks_and_writes_the_same_table(tmp_path):
    one_go = tmp_path / "one-go"
    run_consultant_jax(one_go, _config(), VARIANTS, seeds=5, engine=FakeEngine(), progress=False)
    chunked = tmp_path / "chunked"
    with pytest.raises(KeyboardInterrupt):
        run_consultant_jax(chunked, _config(), VARIANTS, seeds=5, engine=FakeEngine(fail_at=4), progress=False)
    assert len(list((chunked / "jax" / "chunks").glob("*.json"))) == 3  # phase 0 done, phase 1 not begun
    assert not (chunked / "seeds.csv").exists()
    resumed = FakeEngine()
    run_consultant_jax(chunked, _config(), VARIANTS, seeds=5, engine=resumed, progress=False)
    assert resumed.calls == 3  # only phase 1's chunks
    assert (chunked / "seeds.csv").read_bytes() == (one_go / "seeds.csv").read_bytes()
    summary = json.loads((chunked / "summary.json").read_text())
    assert summary == json.loads((one_go / "summary.json").read_text())
    again = FakeEngine()
    run_consultant_jax(chunked, _config(), VARIANTS, seeds=5, engine=again, progress=False)
    assert again.calls == 0 and (chunked / "seeds.csv").read_bytes() == (one_go / "seeds.csv").read_bytes()


def test_the_summary_is_computed_from_the_table(tmp_path):
    summary = run_consultant_jax(tmp_path, _config(), ["none", "asrn"], seeds=9, engine=FakeEngine(), progress=False)
    rows = _rows(tmp_path / "seeds.csv")
    for v in ("none", "asrn"):
        mine = [r for r in rows if r["variant"] == v]
        scores = np.array([float(r["score"]) for r in mine])
        wins = sum(r["success"] == "True" for r in mine)
        e = summary["variants"][v]
        assert e["successes"] == wins == sum(s > 0.5 for s in scores)
        assert e["success_fraction"]["low"] == pytest.approx(wilson_interval(wins, len(mine)).low)
        assert e["score_iqm"]["value"] == pytest.approx(iqm(scores))
    # asrn's fake scores are 0.1 above none's, seed by seed: it wins every pair but ties at 1.0.
    assert summary["variants"]["asrn"]["probability_of_improvement"]["none"]["value"] > 0.5


def test_bad_configuration_is_refused_with_a_clear_error(tmp_path):
    with pytest.raises(UsageError, match="normalisation"):
        check_variants(["none", "normalized"])
    with pytest.raises(UsageError, match="QR-DQN"):
        check_variants(["qrdqn"])
    with pytest.raises(UsageError, match="needs the asrn variant"):
        check_variants(["none", "uniform-matched"])
    with pytest.raises(ValueError, match="sb3"):
        JaxConsultantConfig(algo="sac")
    with pytest.raises(ValueError, match="chunk"):
        JaxConsultantConfig(chunk=0)
    with pytest.raises(ValueError, match="noise_timing"):
        JaxConsultantConfig(noise_timing="later")
    with pytest.raises(ValueError, match="amount"):
        Condition("asrn", -1.0)
    with pytest.raises(ValueError, match="matched_sigma"):
        JaxConsultantParams(variant="uniform-matched")
    with pytest.raises(UsageError, match="2\\*\\*32"):
        run_consultant_jax(tmp_path, _config(), ["none"], seeds=2, seed_start=2**32 - 1, engine=FakeEngine())
    # A folder that holds a run with other settings is refused, named, unless --force.
    run_consultant_jax(tmp_path / "a", _config(), ["none"], seeds=2, engine=FakeEngine(), progress=False)
    with pytest.raises(UsageError, match="seeds.count.*--force"):
        run_consultant_jax(tmp_path / "a", _config(), ["none"], seeds=3, engine=FakeEngine(), progress=False)
    engine = FakeEngine()
    run_consultant_jax(tmp_path / "a", _config(), ["none"], seeds=3, force=True, engine=engine, progress=False)
    assert engine.calls == 2 and len(_rows(tmp_path / "a" / "seeds.csv")) == 3
    # A file asrn did not write is never replaced.
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "seeds.csv").write_text("mine\n")
    with pytest.raises(UsageError, match="not written by asrn"):
        run_consultant_jax(tmp_path / "b", _config(), ["none"], seeds=2, force=True, engine=FakeEngine())


def test_the_command_line_dispatches_to_the_jax_engine(tmp_path, monkeypatch, capsys):
    from asrn.cli import main

    monkeypatch.setattr(engine_module, "JaxEngine", FakeEngine)
    monkeypatch.setenv("XLA_FLAGS", "")  # the command sets one; restored after the test
    out = tmp_path / "run"
    argv = ["consultant", "--engine", "jax", "--smoke", "--seeds", "3", "--chunk", "2", "--no-progress",
            "--variant", "none", "asrn", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    assert len(_rows(out / "seeds.csv")) == 6 and "JAX engine" in capsys.readouterr().out
    assert os.environ["XLA_FLAGS"] == "--xla_cpu_multi_thread_eigen=false"
    assert main(["consultant", "--chunk", "2", "--out", str(tmp_path / "x")]) == 2
    assert "add --engine jax" in capsys.readouterr().err
    assert main(["consultant", "--engine", "jax", "--variant", "qrdqn", "--out", str(tmp_path / "y")]) == 2
    assert "QR-DQN" in capsys.readouterr().err
    assert main(["consultant", "--engine", "jax", "--workers", "2", "--out", str(tmp_path / "z")]) == 2


# --------------------------------------------------------------------------------------------
# The sweep entry
# --------------------------------------------------------------------------------------------


def test_the_sweep_entry_runs_one_unit_as_the_chunked_run_does(tmp_path):
    from asrn.experiments.registry import get_experiment

    exp = get_experiment("consultant-jax")
    assert exp.params_class is JaxConsultantParams
    run_consultant_jax(tmp_path, _config(), ["none", "asrn"], seeds=3, engine=FakeEngine(), progress=False)
    rows = {(r["variant"], int(r["seed"])): r for r in _rows(tmp_path / "seeds.csv")}
    engine = FakeEngine()
    for variant in ("none", "asrn"):
        params = JaxConsultantParams(smoke=True, variant=variant)
        unit = run_consultant_jax_unit(params, 2, engine=engine)
        assert unit["score"] == float(rows[(variant, 2)]["score"])
        assert unit["asrn_noised"] == int(rows[(variant, 2)]["asrn_noised"])
    assert engine.programs == 1  # one compile serves every condition of a setting


# --------------------------------------------------------------------------------------------
# The dose-response study
# --------------------------------------------------------------------------------------------


def _sb3_folder(path: Path, algo: str, rows: list[tuple[str, int, float]]) -> Path:
    path.mkdir(parents=True)
    (path / "run.json").write_text(json.dumps({"experiment": "consultant", "algo": algo, "config": {}}))
    with open(path / "seeds.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["seed", "variant", "score", "success"])
        for v, s, score in rows:
            w.writerow([s, v, score, score > 0.5])
    return path


def test_the_dose_response_writes_its_table_summary_and_figure_from_the_runs(tmp_path):
    sb3 = _sb3_folder(tmp_path / "sb3", "dqn", [("none", s, 0.4 + 0.1 * s) for s in range(4)] + [("asrn", 0, 0.9)])
    out = tmp_path / "dose"
    engine = FakeEngine()
    summary = run_dose_response(out, ["dqn"], seeds=4, chunk=2, smoke=True, engine=engine, progress=False,
                                     compare=[sb3])  # fmt: skip
    assert engine.programs == 2 and engine.calls == 4  # asrn at c = 1 first (2 x 1 seeds), then the 10 others
    rows = _rows(out / "seeds.csv")
    assert list(rows[0])[:6] == ["algo", "condition", "amount", "seed", "score", "success"]
    assert len(rows) == 2 * len(dose_config.AMOUNTS) * 4
    for name in ("summary.json", "summary.md", "dose-response.png", "run.json", "dqn/matched_sigma.json",
                 "cross-check.md", "cross-check.json"):  # fmt: skip
        assert (out / name).is_file(), name
    s = summary["algos"]["dqn"]
    assert s["sigma_matched"] == pytest.approx(2.0)
    for c in dose_config.AMOUNTS:
        key = f"{c:g}"
        for cond in ("asrn", "uniform"):
            mine = [r for r in rows if r["condition"] == cond and float(r["amount"]) == c]
            cell = s["conditions"][cond][key]
            assert cell["successes"] == sum(r["success"] == "True" for r in mine) and cell["n_seeds"] == 4
            assert cell["score_iqm"]["value"] == pytest.approx(iqm(np.array([float(r["score"]) for r in mine])))
            # Both conditions add the same RMS noise: 2c (asrn, the fake's), c * sigma_matched (uniform).
            assert cell["noise_rms"] == pytest.approx(2.0 * c)
        if c == 0:
            continue
        (d,) = [d for d in s["comparisons"] if (d["x"], d["y"], d["amount"]) == ("asrn", "uniform", c)]
        a = np.array([r["success"] == "True" for r in rows if r["condition"] == "asrn" and float(r["amount"]) == c])
        u = np.array([r["success"] == "True" for r in rows if r["condition"] == "uniform" and float(r["amount"]) == c])
        assert d["success_fraction"]["value"] == pytest.approx(a.mean() - u.mean())
        assert d["success_fraction"]["low"] <= d["success_fraction"]["value"] <= d["success_fraction"]["high"]
        assert d["discordant"] == [int(np.sum(a & ~u)), int(np.sum(~a & u))]
        assert 0.0 <= d["p_value"] <= d["p_holm"] <= 1.0
    # At c = 0 both conditions are the plain learner: identical rows.
    zero = [r for r in rows if float(r["amount"]) == 0.0]
    by = {c: [r["score"] for r in zero if r["condition"] == c] for c in ("asrn", "uniform")}
    assert by["asrn"] == by["uniform"]
    cross = json.loads((out / "cross-check.json").read_text())["algos"]["dqn"]
    assert cross["none"]["sb3"]["successes"] == 2 and cross["none"]["sb3"]["n_seeds"] == 4
    assert cross["none"]["jax"]["successes"] == s["conditions"]["asrn"]["0"]["successes"]
    assert cross["asrn"]["jax"]["n_seeds"] == 4 and cross["asrn"]["sb3"]["n_seeds"] == 1


def test_the_dose_response_resumes_and_refuses_what_it_cannot_do(tmp_path):
    out = tmp_path / "dose"
    with pytest.raises(KeyboardInterrupt):
        run_dose_response(out, ["dqn"], seeds=4, chunk=2, smoke=True, engine=FakeEngine(fail_at=3), progress=False)
    engine = FakeEngine()
    run_dose_response(out, ["dqn"], seeds=4, chunk=2, smoke=True, engine=engine, progress=False)
    assert engine.calls == 2
    fresh = tmp_path / "fresh"
    run_dose_response(fresh, ["dqn"], seeds=4, chunk=2, smoke=True, engine=FakeEngine(), progress=False)
    assert (out / "seeds.csv").read_bytes() == (fresh / "seeds.csv").read_bytes()
    with pytest.raises(UsageError, match="include 1"):
        run_dose_response(tmp_path / "x", ["dqn"], seeds=2, amounts=(0.0, 2.0), engine=FakeEngine())
    with pytest.raises(UsageError, match="one of dqn, ppo"):
        run_dose_response(tmp_path / "x", ["a2c"], seeds=2, engine=FakeEngine())


def test_newcombe_and_paired_intervals_by_hand():
    d = crosscheck.newcombe_difference(10, 10, 5, 10)
    assert d["value"] == 0.5 and d["low"] < 0.5 < d["high"] <= 1.0
    same = report.paired_difference(np.ones(20), np.ones(20), np.mean)
    assert (same.value, same.low, same.high) == (0.0, 0.0, 0.0)
    up = report.paired_difference(np.arange(20.0) + 1, np.arange(20.0), np.mean)
    assert (up.value, up.low, up.high) == (1.0, 1.0, 1.0)  # every pair differs by 1: no spread


# --------------------------------------------------------------------------------------------
# The real engine, at smoke size
# --------------------------------------------------------------------------------------------


def _real_agents() -> None:
    pytest.importorskip("jax")
    for module in ("asrn.jax.envs", "asrn.jax.scheme", "asrn.jax.dqn"):
        pytest.importorskip(module)


def test_the_real_engine_runs_the_consultant_and_c_zero_is_none(tmp_path):
    _real_agents()
    from asrn.experiments.consultant_jax.chunks import run_chunks

    config = _config(chunk=2)
    summary = run_consultant_jax(OutputDir(tmp_path, force=True), config, ["none", "asrn"], seeds=2, progress=False)
    rows = _rows(tmp_path / "seeds.csv")
    assert len(rows) == 4 and summary["variants"]["asrn"]["n_seeds"] == 2
    asrn = [r for r in rows if r["variant"] == "asrn"]
    assert all(r["asrn_calibrated"] == "True" and int(r["asrn_noised"]) > 0 for r in asrn)
    # none has no ASRN noise: its fields as the SB3 engine writes them (no scheme there)
    none = [r for r in rows if r["variant"] == "none"]
    assert [(r["asrn_calibrated"], r["asrn_noised"], r["asrn_noise_var_sum"], r["asrn_noise_rms"]) for r in none] == [
        ("False", "0", "0.0", "nan")
    ] * 2
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["hyper"]["steps"] == 256 and run["hyper"]["gamma"] == 0.9 and run["jax"]["versions"]["jax"]
    assert len(run["code_sha256"]) == 1
    # c = 0 is the plain learner: asrn at amount 0 gives the none rows exactly (same shape: no new compile).
    study = run_chunks(OutputDir(tmp_path / "zero", force=True), "z", config, [[Condition("none"),
                       Condition("asrn", 0.0)]], 2, 0, False, False, engine_module.JaxEngine(), "m.json")  # fmt: skip
    none, zero = study.rows[:2], study.rows[2:]
    assert [r["score"] for r in none] == [r["score"] for r in zero] == [float(r["score"]) for r in rows[:2]]
    assert [r["td_interesting_final"] for r in none] == [r["td_interesting_final"] for r in zero]


def test_the_allocation_controls_are_scaled_to_asrns_noise_rms_from_their_probes(tmp_path):
    out = tmp_path / "alloc"
    conditions = ["asrn", "uniform", "inverted", "oracle-boring"]
    summary = run_dose_response(out, ["dqn"], seeds=4, chunk=2, smoke=True, engine=FakeEngine(), progress=False,
                                conditions=conditions, amounts=(0.0, 1.0, 2.0))  # fmt: skip
    rows = _rows(out / "seeds.csv")
    # The probes set the controls' scale and are no rows of the study.
    assert {r["condition"] for r in rows} == set(conditions)
    assert len(rows) == len(conditions) * 3 * 4
    record = json.loads((out / "dqn" / "matched_sigma.json").read_text())
    # The fake's inverted allocation gives 0.8 of asrn's RMS, its oracle-boring half the variance.
    assert record["factors"]["inverted"] == pytest.approx(1.25)
    assert record["factors"]["oracle-boring"] == pytest.approx(math.sqrt(2.0))
    s = summary["algos"]["dqn"]
    assert s["factors"] == pytest.approx(record["factors"])
    # Matched on the noise per learned transition (the fake learns 120 per run): oracle-boring puts
    # sqrt(2) times asrn's per-reward RMS on the half of the rewards it noises.
    for c in (1.0, 2.0):
        cell = {cond: s["conditions"][cond][f"{c:g}"] for cond in conditions}
        for cond in conditions:
            assert cell[cond]["noise_rms_learned"] == pytest.approx(2.0 * c * math.sqrt(100 / 120)), (cond, c)
        assert cell["inverted"]["noise_rms"] == pytest.approx(2.0 * c)
        assert cell["oracle-boring"]["noise_rms"] == pytest.approx(2.0 * c * math.sqrt(2.0))
    oracle = [r for r in rows if r["condition"] == "oracle-boring" and float(r["amount"]) == 2.0]
    assert all(float(r["noise_rms_interesting"]) == 0.0 < float(r["noise_rms_boring"]) for r in oracle)
    assert all(float(r["noise_marked_only"]) == 1.0 for r in oracle)
    pairs = {(d["x"], d["y"], d["amount"]) for d in s["comparisons"]}
    for c in (1.0, 2.0):
        for other in ("uniform", "inverted", "oracle-boring"):
            assert ("asrn", other, c) in pairs
    assert all(0.0 <= d["p_value"] <= d["p_holm"] <= 1.0 for d in s["comparisons"])
    assert "Holm" in (out / "summary.md").read_text()


def test_the_dose_response_runs_the_deep_bandit_it_is_given(tmp_path):
    out = tmp_path / "trap"
    summary = run_dose_response(out, ["dqn"], seeds=2, chunk=2, smoke=True, engine=FakeEngine(), progress=False,
                                amounts=(0.0, 1.0), sigma=40.0, mu_boring=0.5, loss="mse")  # fmt: skip
    s = summary["algos"]["dqn"]
    assert (s["sigma_interesting"], s["mu_boring"], s["loss"]) == (40.0, 0.5, "mse")
    config = json.loads((out / "run.json").read_text())["algos"]["dqn"]["config"]
    assert (config["sigma_interesting"], config["mu_boring"], config["loss"]) == (40.0, 0.5, "mse")
    assert "boring reward 0.5, interesting sigma 40, mse loss" in (out / "summary.md").read_text()


def test_the_dose_response_options_are_refused_outside_it_and_bad_ones_by_name(tmp_path, capsys):
    from asrn.cli import main

    for extra in (["--conditions", "inverted"], ["--amounts", "1"], ["--loss", "mse"]):
        assert main(["consultant", "--engine", "jax", "--seeds", "2", "--out", str(tmp_path / "a"), *extra]) == 2
        assert "option of the dose-response" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()
    with pytest.raises(UsageError, match="conditions"):
        run_dose_response(tmp_path / "b", ["dqn"], seeds=2, conditions=["asrn", "oracle"], engine=FakeEngine())
    with pytest.raises(UsageError, match="PPO"):
        run_dose_response(tmp_path / "b", ["ppo"], seeds=2, loss="mse", engine=FakeEngine())


def test_the_engines_choices_are_the_environments_actions():
    from asrn.jax import envs

    assert (engine_module.BORING, engine_module.INTERESTING) == (envs.BORING, envs.INTERESTING)


def test_report_only_without_algorithms_reports_those_the_folder_holds(tmp_path, capsys):
    from asrn.cli import main

    out = tmp_path / "dqn-only"
    run_dose_response(out, ["dqn"], seeds=2, chunk=2, smoke=True, engine=FakeEngine(), progress=False,
                      amounts=(0.0, 1.0))  # fmt: skip
    before = json.loads((out / "summary.json").read_text())
    assert main(["consultant", "--engine", "jax", "--dose-response", "--report-only", "--out", str(out)]) == 0
    after = json.loads((out / "summary.json").read_text())
    assert (
        list(after["algos"]) == ["dqn"]
        and after["algos"]["dqn"]["comparisons"] == before["algos"]["dqn"]["comparisons"]
    )
