"""asrn suite: the task table, refusals before anything is written, resume after an interruption,
the code digest, and the per-task verdicts."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from asrn import stats
from asrn.cli import main
from asrn.experiments.suite import report, tasks


def test_the_table_names_a_source_for_every_setting():
    for t in tasks.TASKS.values():
        assert t.group in tasks.GROUPS
        for algo in tasks.ALGOS:
            assert t.source[algo] in tasks.SOURCES
            assert t.budget[algo] > 0
        assert t.r_ref is None or math.isfinite(t.r_ref)
        assert (t.r_ref is None) == (t.group == "minatar")
    ids = [t.id for t in tasks.select()]
    assert "CartPole-v1" in ids and "Catch-bsuite+noise10" in ids and not any("MinAtar" in i for i in ids)
    assert [t.id for t in tasks.select(["minatar"])] == [t for t in tasks.TASKS if t.endswith("MinAtar")]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--tasks", "CartPole-v2"], "unknown task 'CartPole-v2' (did you mean CartPole-v1"),
        (["--tasks", "MNISTBandit-bsuite"], "cannot run here"),
        (["--seeds", "0"], "--seeds"),
        (["--seed-start", str(2**32)], "2**32"),
        (["--variant", "uniform-matched"], "needs asrn"),
        (["--variant", "qrdqn"], "--variant 'qrdqn'"),
        (["--chunk", "0"], "--chunk"),
    ],
)
def test_bad_input_is_refused_in_one_line_before_anything_is_written(tmp_path, capsys, argv, message):
    pytest.importorskip("jax")
    out = tmp_path / "suite"
    assert main(["suite", "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize(
    ("argv", "seeds"),
    [([], 30), (["--smoke"], 2), (["--smoke", "--seeds", "30"], 30), (["--smoke", "--seeds", "5"], 5)],
)
def test_smoke_sizes_only_an_absent_seeds(tmp_path, monkeypatch, argv, seeds):
    pytest.importorskip("gymnax")
    from asrn._io import UsageError
    from asrn.experiments.suite import run

    seen = []

    def stop(out, config, force, *rest):
        seen.append(config)
        raise UsageError("stopped before anything ran")

    monkeypatch.setattr(run, "check", stop)
    out = tmp_path / "suite"
    assert main(["suite", "--tasks", "DeepBandit-asrn", "--out", str(out), *argv]) == 2
    assert [c.seeds for c in seen] == [seeds] and not out.exists()


def test_a_chunk_larger_than_memory_is_refused_before_any_compile_or_folder(tmp_path, monkeypatch, capsys):
    """--chunk 50000 compiled for a minute, then XLA failed to allocate it; refused before, with the
    estimate (the scheme's calibration buffer counted) and the largest --chunk that fits."""
    pytest.importorskip("gymnax")
    import re

    from asrn.experiments.suite import engine, run
    from asrn.jax import runner

    monkeypatch.setattr(runner, "available_memory", lambda: 4 * 2**30)
    monkeypatch.setattr(engine, "Program", lambda *a, **k: pytest.fail("compiled"))
    out = tmp_path / "suite"
    argv = ["suite", "--tasks", "DeepBandit-asrn", "--algo", "dqn", "--seeds", "50000", "--chunk", "50000"]
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "--chunk 50000 of DeepBandit-asrn under DQN: a batch of 50000 runs needs about" in err
    fits = int(re.search(r"the largest that fits is --chunk (\d+)$", err).group(1))
    config = run.SuiteConfig(tasks=("DeepBandit-asrn",), algos=("dqn",), seeds=50000, chunk=50000)
    estimate = run.batch_bytes(config, config.task_rows[0], "dqn")
    agent = engine.agent_config(config.task_rows[0], "dqn")
    assert estimate(1) - run.FIXED_BYTES >= 16 * engine.calibration(agent)  # K updates and rewards, sorted
    assert estimate(fits) <= 0.9 * 4 * 2**30 < estimate(fits + 1)
    assert not out.exists()
    assert main([*argv, "--workers", "2", "--out", str(out)]) == 2  # two programs at once on this machine
    err = capsys.readouterr().err.strip()
    assert "on 2 workers" in err and int(re.search(r"--chunk (\d+)$", err).group(1)) < fits
    assert not out.exists()


def test_a_foreign_file_at_a_chunk_path_is_refused_before_anything_runs(tmp_path, tiny, capsys):
    from asrn.experiments.suite.run import check

    chunk = tmp_path / "s" / "runs" / "DeepBandit-asrn" / "dqn" / "chunks" / "asrn-0000.json"
    chunk.parent.mkdir(parents=True)
    chunk.write_text("{}")
    from asrn._io import UsageError

    with pytest.raises(UsageError, match="asrn-0000.json"):
        check(tmp_path / "s", tiny, force=True)


def test_list_prints_the_table(capsys):
    assert main(["suite", "--list"]) == 0
    text = capsys.readouterr().out
    for t in tasks.TASKS:
        assert t in text
    assert "MNISTBandit-bsuite" in text and "not run" in text


def _rows(diffs: dict[str, list[float]], base: float = 0.0) -> list[dict]:
    rows = []
    for task, d in diffs.items():
        for seed, x in enumerate(d):
            for variant, value in (("none", base), ("asrn", base + x), ("uniform-matched", base + x / 2)):
                rows.append(
                    {
                        "task": task,
                        "group": "bsuite",
                        "algo": "dqn",
                        "variant": variant,
                        "seed": seed,
                        "final_return": value + 0.01 * seed,
                        "normalized": value + 0.01 * seed,
                        "r_ref": 1.0,
                        "sigma": 0.0,
                        "asrn_noise_rms": math.nan,
                    }
                )
    return rows


def test_verdicts_follow_the_paired_intervals():
    rows = _rows({"Catch-bsuite": [1.0] * 10, "DeepSea-bsuite-10": [-1.0] * 10, "UmbrellaChain-bsuite": [1, -1] * 5})
    per = {t["task"]: t["comparisons"]["asrn - none"] for t in report.task_summary(rows)}
    assert per["Catch-bsuite"]["verdict"] == "helps"
    assert per["DeepSea-bsuite-10"]["verdict"] == "hurts"
    assert per["UmbrellaChain-bsuite"]["verdict"] == "unresolved"
    assert per["UmbrellaChain-bsuite"]["detectable"] > 0
    agg = report.aggregate(rows)["dqn"]
    assert agg["verdicts"]["asrn - none"] == {"helps": 1, "hurts": 1, "unresolved": 1, "no difference": 0}
    # Per task: 1 (every seed better), 0 (every seed worse), 0.5 (half and half): the mean is 0.5.
    assert agg["p_improvement"]["asrn > none"]["value"] == pytest.approx(0.5)


def test_holm_verdicts_correct_for_the_reports_family():
    """Each comparison's p is the paired sign-flip test's, Holm-adjusted over every comparison in the
    report: a win on all 10 seeds (exact p = 2 / 1024) survives a family of 20 comparisons and not
    one of 28, while the uncorrected interval calls it "helps" either way."""
    others = [t for t in tasks.TASKS if t != "Catch-bsuite" and "MinAtar" not in t]
    for n_null, expected in ((9, "helps"), (13, "unresolved")):
        diffs = {"Catch-bsuite": [1.0] * 10} | {t: [1.0, -1.0] * 5 for t in others[:n_null]}
        rows = _rows(diffs)
        per = report.task_summary(rows)
        family = [e for t in per for e in t["comparisons"].values()]
        assert len(family) == 2 * (n_null + 1)
        win = next(t for t in per if t["task"] == "Catch-bsuite")["comparisons"]["asrn - none"]
        assert win["verdict"] == "helps"
        assert win["p"] == pytest.approx(2 / 1024)
        assert win["verdict_holm"] == expected
        np.testing.assert_allclose([e["p_holm"] for e in family], stats.holm_adjust(np.array([e["p"] for e in family])))
        assert all(
            e["verdict_holm"] == "unresolved"
            for t in per
            if t["task"] != "Catch-bsuite"
            for e in t["comparisons"].values()
        )
        agg = report.aggregate(rows)["dqn"]
        helps = int(expected == "helps")
        assert agg["verdicts_holm"]["asrn - none"] == {
            "helps": helps,
            "hurts": 0,
            "unresolved": n_null + 1 - helps,
            "no difference": 0,
        }
        assert agg["verdicts"]["asrn - none"]["helps"] == 1
        assert f"Holm: {expected}" in report._verdict_text(win)


def test_equal_pairs_are_no_difference_and_no_noise_is_flagged():
    """Every seed's pair equal: "no difference", not "unresolved"; flagged when no noise was added."""
    rows = _rows({"Catch-bsuite": [0.0] * 10, "DeepSea-bsuite-10": [0.0] * 10})
    for r in rows:
        if r["task"] == "Catch-bsuite" and r["variant"] == "asrn":
            r["asrn_noise_rms"] = 0.0  # ASRN measured no noise: the plain learner's runs
        if r["task"] == "DeepSea-bsuite-10" and r["variant"] == "asrn":
            r["asrn_noise_rms"] = 0.5  # noise added, the scores equal all the same (a ceiling)
    per = {t["task"]: t["comparisons"] for t in report.task_summary(rows)}
    assert per["Catch-bsuite"]["asrn - none"]["verdict"] == "no difference"
    assert per["Catch-bsuite"]["asrn - none"]["no_noise"] is True
    assert per["Catch-bsuite"]["asrn - uniform-matched"]["no_noise"] is True  # the rows' sigma is 0
    assert per["DeepSea-bsuite-10"]["asrn - none"]["verdict"] == "no difference"
    assert per["DeepSea-bsuite-10"]["asrn - none"]["no_noise"] is False
    agg = report.aggregate(rows)["dqn"]
    assert agg["verdicts"]["asrn - none"] == {"helps": 0, "hurts": 0, "unresolved": 0, "no difference": 2}
    text_rows = [report._verdict_text(per[t]["asrn - none"]) for t in ("Catch-bsuite", "DeepSea-bsuite-10")]
    assert text_rows == [
        "no difference: no noise added, the same runs",
        "no difference: every seed scores the same",
    ]


@pytest.fixture(scope="module")
def tiny():
    pytest.importorskip("jax")
    pytest.importorskip("gymnax")
    from asrn.experiments.suite.run import SuiteConfig

    return SuiteConfig(
        tasks=("DeepBandit-asrn",),
        algos=("dqn",),
        seeds=3,
        chunk=1,
        smoke=True,
        eval_episodes=4,
        random_episodes=20,
        curve_points=6,
    )


def _run(path, config, **kw):
    from asrn._io import OutputDir
    from asrn.experiments.suite.run import run_suite
    from asrn.experiments.suite.write import write_outputs

    force = kw.pop("force", False)
    out = OutputDir(path, force=force or kw.get("report_only", False))  # a report rewrites the outputs
    result = run_suite(out, config, force=force, progress=False, **kw)
    write_outputs(out, config, result, 0.0)
    return result


def test_an_interrupted_suite_resumes_to_the_same_runs(tmp_path, tiny, monkeypatch):
    from asrn.experiments.suite import run

    whole = _run(tmp_path / "whole", tiny)
    assert whole.computed == 9 and len(whole.rows) == 9
    real, calls = run.compute_chunk, []

    def dies_on_the_fourth(*args, **kwargs):
        calls.append(1)
        if len(calls) == 4:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(run, "compute_chunk", dies_on_the_fourth)
    with pytest.raises(KeyboardInterrupt):
        _run(tmp_path / "cut", tiny)
    monkeypatch.setattr(run, "compute_chunk", real)
    resumed = _run(tmp_path / "cut", tiny)
    assert resumed.computed == 6  # the three chunks written before the interruption are read back
    assert (tmp_path / "cut" / "runs.csv").read_bytes() == (tmp_path / "whole" / "runs.csv").read_bytes()
    sigma = [r["sigma"] for r in resumed.rows if r["variant"] == "uniform-matched"]
    assert len(set(sigma)) == 1 and sigma[0] > 0


def test_a_resume_under_other_training_code_is_refused(tmp_path, tiny, monkeypatch):
    from asrn._io import UsageError
    from asrn.experiments.suite import run

    _run(tmp_path / "s", tiny)
    real = run.code_files()
    monkeypatch.setattr(run, "code_files", lambda: {**real, "asrn.jax.dqn": "0" * 64})
    with pytest.raises(UsageError, match=r"other code \(asrn.jax.dqn changed since\)"):
        _run(tmp_path / "s", tiny)
    again = _run(tmp_path / "s", tiny, force=True)
    assert again.computed == 9


def test_report_only_reports_the_finished_pairs_and_trains_nothing(tmp_path, tiny, monkeypatch):
    """``--report``: the (task, algo) pairs whose chunks are all done are reported as a full run
    reports them, the others named and left out; a half-done pair is left out, nothing computed."""
    import dataclasses

    from asrn._io import UsageError
    from asrn.experiments.suite import run

    whole = _run(tmp_path / "s", tiny)
    csv = (tmp_path / "s" / "runs.csv").read_bytes()
    both = dataclasses.replace(tiny, algos=("dqn", "ppo"))
    monkeypatch.setattr(run, "compute_chunk", lambda *a, **k: pytest.fail("--report trained a chunk"))
    got = _run(tmp_path / "s", both, report_only=True)
    assert got.computed == 0 and got.left_out == ["DeepBandit-asrn/ppo"]
    assert len(got.rows) == len(whole.rows) and (tmp_path / "s" / "runs.csv").read_bytes() == csv
    summary = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert summary["meta"]["left_out"] == ["DeepBandit-asrn/ppo"]
    assert (
        "Left out, some of their chunks not done yet: DeepBandit-asrn/ppo."
        in (tmp_path / "s" / "summary.md").read_text()
    )
    (tmp_path / "s" / "runs" / "DeepBandit-asrn" / "dqn" / "chunks" / "asrn-0002.json").unlink()
    with pytest.raises(UsageError, match="no task and algorithm of these has every chunk done"):
        _run(tmp_path / "s", tiny, report_only=True)
    with pytest.raises(UsageError, match="holds no suite's runs"):
        _run(tmp_path / "empty", tiny, report_only=True)


def test_the_rows_hold_what_the_report_reads(tmp_path, tiny):
    result = _run(tmp_path / "r", tiny)
    by = {r["variant"]: r for r in result.rows if r["seed"] == 0}
    assert by["none"]["asrn_noised"] == 0 and not by["none"]["asrn_calibrated"]
    assert by["asrn"]["asrn_noised"] > 0 and by["asrn"]["asrn_noise_rms"] > 0
    assert np.isclose(by["uniform-matched"]["sigma"], result.sigmas[("DeepBandit-asrn", "dqn")])
    for r in result.rows:
        assert math.isfinite(r["final_return"]) and math.isfinite(r["normalized"])
    for name in ("runs.csv", "summary.json", "summary.md", "report.html", "figures/forest-dqn.png"):
        assert (tmp_path / "r" / name).is_file()


def test_every_task_builds_its_agents_at_whole_blocks():
    pytest.importorskip("jax")
    from asrn.experiments.suite.engine import agent_config

    for t in tasks.TASKS.values():
        for algo in tasks.ALGOS:
            cfg = agent_config(t, algo)
            unit = cfg.train_freq if algo == "dqn" else cfg.n_envs * cfg.n_steps
            assert cfg.steps % unit == 0 and 0 <= cfg.steps - t.budget[algo] < unit
            smoke = agent_config(t, algo, smoke=True)
            assert smoke.steps < cfg.steps


def test_a_rerun_rewrites_its_own_outputs_and_refuses_a_foreign_one(tmp_path, tiny, capsys):
    out = tmp_path / "s"
    argv = ["suite", "--smoke", "--tasks", "DeepBandit-asrn", "--algo", "dqn", "--no-progress", "--out", str(out)]
    assert main(argv) == 0
    first = (out / "runs.csv").read_bytes()
    assert main(argv) == 0  # every chunk on disk: nothing computed, the same outputs
    assert (out / "runs.csv").read_bytes() == first
    (out / "summary.md").write_text("mine")
    assert main(argv) == 2
    assert "summary.md" in capsys.readouterr().err
