"""``asrn study``: the files each study writes, their schema, the report, and bad input."""

from __future__ import annotations

import csv
import json

import pytest

from asrn.cli import main
from asrn.experiments.registry import get_experiment
from asrn.experiments.studies.config import STUDIES, boring_arms, study_runs

SETTINGS = {"many-boring": {"boring_arms"}, "long-games": {"pulls", "calibration"}, "changing": {"scenario"}}


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("studies")
    assert main(["study", "all", "--smoke", "--agents", "40", "--seed", "3", "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize("study", STUDIES)
def test_each_study_writes_its_files_with_the_stated_schema(smoke, study):
    folder = smoke / study
    for name in ("curves.csv", "summary.json", f"{study}.png", f"{study}.pdf"):
        assert (folder / name).is_file() and (folder / name).stat().st_size > 0
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["agents"] == 40 and summary["seed"] == 3
    assert len(summary["rows"]) == len(study_runs(study, smoke=True))
    for row in summary["rows"]:
        assert SETTINGS[study] <= set(row)
        assert row["agents"] == 40 and isinstance(row["asrn"], bool)
        assert row["refit"] == ("none" if not row["asrn"] else row["refit"]) and row["refit"] in (
            "none",
            "frozen",
            "window",
            "periodic",
        )
        f = row["fraction_best"]
        assert 0.0 <= f["low"] <= f["value"] + 1e-12 and f["value"] <= f["high"] + 1e-12 and f["high"] <= 1.0
        assert f["value"] * 40 == pytest.approx(round(f["value"] * 40))
    with open(folder / "curves.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {"pull", "fraction_best", "mean_regret", "strategy", "refit"} <= set(rows[0])
    assert all(0.0 <= float(r["fraction_best"]) <= 1.0 for r in rows)


def test_the_report_names_every_study(smoke):
    text = (smoke / "report.md").read_text()
    for study in STUDIES:
        assert f"## {study}" in text and f"{study}/{study}.png" in text
    assert (smoke / "report.html").stat().st_size > 10_000  # figures embedded


def test_same_seed_same_numbers_and_the_strategies_share_their_agents(tmp_path, smoke):
    assert main(["study", "many-boring", "--smoke", "--agents", "40", "--seed", "3", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "many-boring" / "curves.csv").read_bytes() == (smoke / "many-boring" / "curves.csv").read_bytes()
    # Until ASRN's first noised reward (K + 1 = 101 pulls at smoke scale) with and without are one run.
    with open(tmp_path / "many-boring" / "curves.csv", newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["boring_arms"] == "3" and int(r["pull"]) < 100]
    off = [r["fraction_best"] for r in rows if r["asrn"] == "False"]
    on = [r["fraction_best"] for r in rows if r["asrn"] == "True"]
    assert off == on and len(off) > 10


def test_rerun_needs_force_and_bad_input_is_one_line_exit_2(tmp_path, smoke, capsys):
    assert main(["study", "changing", "--smoke", "--out", str(smoke)]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["study", "changing", "--agents", "0", "--out", str(tmp_path)]) == 2
    assert main(["study", "changing", "--seed", "-1", "--out", str(tmp_path)]) == 2
    with pytest.raises(SystemExit):
        main(["study", "everything", "--out", str(tmp_path)])


def test_many_boring_with_one_boring_arm_is_fig_2s_bandit():
    arms = boring_arms(1)
    assert arms.mu == (0.0, 1.0) and arms.sigma == (0.0, 10.0)
    assert boring_arms(3).sigma == (0.0, 0.25, 0.5, 10.0)


def test_the_karmed_sweep_experiment_runs_a_unit():
    exp = get_experiment("karmed")
    params = exp.make_params(
        {"boring_arms": 2, "agents": 30, "pulls": 500, "asrn": True, "refit": "periodic", "calibration": 20}
    )
    row = exp.run(params, 0)
    assert row["n_agents"] == 30 and 0 <= row["n_best"] <= 30 and row["mean_regret"] >= 0.0
    assert exp.run(params, 0) == row
    with pytest.raises(ValueError, match="swap"):
        exp.make_params({"boring_arms": 3, "scenario": "swap"})
