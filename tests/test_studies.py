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
    for study in (*STUDIES, "rebooted"):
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


# Each run of the three studies at smoke scale, 40 agents, seed 3: (agents on the best arm at the end,
# mean regret per pull to 4 decimals), as the simulator gave them before the rebooted options (the
# learner's epsilon floor and reboot actions, the study) were added: those options leave them alone.
BEFORE_REBOOTS = {
    "many-boring": [(27, 0.4033), (32, 0.4048), (29, 0.5374), (22, 0.6541), (26, 0.6699), (14, 0.771)],
    "long-games": [
        (28, 0.3826),
        (30, 0.4013),
        (0, 0.7889),
        (32, 0.2958),
        (29, 0.3187),
        (9, 0.5698),
        (0, 0.9779),
        (34, 0.2593),
        (32, 0.2074),
        (9, 0.6139),
    ],
    "changing": [(39, 0.3473), (33, 0.4029), (29, 0.4122), (31, 0.3982), (29, 0.3478), (24, 0.3675), (27, 0.3631)]
    + [(29, 0.3428)],
}


@pytest.mark.parametrize("study", STUDIES)
def test_the_default_conditions_of_the_other_studies_are_unchanged(smoke, study):
    summary = json.loads((smoke / study / "summary.json").read_text())
    got = [(round(r["fraction_best"]["value"] * 40), round(r["regret"], 4)) for r in summary["rows"]]
    assert got == BEFORE_REBOOTS[study]
    learner = summary["learner"]
    assert learner["epsilon_min"] == 0.0 and learner["reboot_epsilon"] is False and learner["reboot_alpha"] == 1.0
    for run in study_runs(study, smoke=True):
        assert run.strategy.asrn is None or run.strategy.asrn.n_bins == 10


def test_rebooted_writes_agents_summary_curves_and_figure(smoke):
    from asrn.experiments.studies.rebooted import AGENT_FIELDS, COMPARISONS, condition_names

    names = condition_names(10**4)
    assert names[-2:] == ["asrn-k100", "asrn-k300"]  # the scan's points that no named condition holds
    folder = smoke / "rebooted"
    for name in ("agents.csv", "curves.csv", "summary.json", "rebooted.png", "rebooted.pdf"):
        assert (folder / name).is_file() and (folder / name).stat().st_size > 0
    with open(folder / "agents.csv", newline="") as fh:
        reader = csv.DictReader(fh)
        assert reader.fieldnames == AGENT_FIELDS == ["condition", "pulls", "agent", "good_share", "gain"]
        rows = list(reader)
    assert len(rows) == 40 * len(names)
    assert [r["condition"] for r in rows[::40]] == names
    assert all(0.0 <= float(r["good_share"]) <= 1.0 and int(r["pulls"]) == 10**4 for r in rows)
    # Each good share is a count of pulls out of T.
    assert all(float(r["good_share"]) * 10**4 == pytest.approx(round(float(r["good_share"]) * 10**4)) for r in rows)
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["pulls"] == 10**4 and summary["agents"] == 40 and summary["seed"] == 3
    assert [r["condition"] for r in summary["rows"]] == names
    for row in summary["rows"]:
        mine = [r for r in rows if r["condition"] == row["condition"]]
        for key in ("good_share", "gain"):
            est = row[key]
            values = [float(r[key]) for r in mine]
            assert est["value"] == pytest.approx(sum(values) / len(values))
            assert est["low"] <= est["value"] <= est["high"]
            groups = est["groups_of_10"]
            assert groups["groups"] == 4 and groups["low"] <= groups["high"]
        assert 0.0 <= row["good_share"]["low"] and row["good_share"]["high"] <= 1.0
        periodic = row["condition"].startswith(("rasrn", "reboot-"))
        assert row["reboots"] == ([2000, 4000, 6000, 8000] if periodic else [])
        assert row["noise"] == ("none" if row["condition"].endswith("nonoise") or not row["asrn"] else "asrn")
    pure = next(r for r in summary["rows"] if r["condition"] == "pure")
    assert pure["epsilon"] == 0.0 and not pure["asrn"]
    # The paired family, Holm-adjusted, read off the agents' rows.
    comps = summary["comparisons"]
    assert [(c["x"], c["y"]) for c in comps] == [(x, y) for x, y, _ in COMPARISONS]
    good = {n: [float(r["good_share"]) for r in rows if r["condition"] == n] for n in names}
    for c in comps:
        diffs = [a - b for a, b in zip(good[c["x"]], good[c["y"]], strict=True)]
        assert c["mean_difference"]["value"] == pytest.approx(sum(diffs) / 40)
        assert (c["better"], c["worse"]) == (sum(d > 0 for d in diffs), sum(d < 0 for d in diffs))
        assert c["p_value"] <= c["p_holm"] <= 1.0
    assert [p["calibration"] for p in summary["calibration_scan"]] == [100, 300, 1000]
    text = (smoke / "report.md").read_text()
    assert "## rebooted" in text and "rebooted/rebooted.png" in text
    assert "## rebooted: paired comparisons" in text and "Holm" in text and "## rebooted: calibration scan" in text


def test_rebooted_options_and_bad_pulls(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["study", "rebooted", "--agents", "20", "--pulls", "500", "--seed", "1", "--out", str(out)]) == 0
    summary = json.loads((out / "rebooted" / "summary.json").read_text())
    assert summary["pulls"] == 500 and summary["agents"] == 20
    assert {r["period"] for r in summary["rows"] if r["condition"].startswith("rasrn")} == {100}
    assert not (out / "many-boring").exists()
    assert main(["study", "rebooted", "--pulls", "50", "--out", str(tmp_path / "bad")]) == 2
    assert "--pulls" in capsys.readouterr().err
    assert main(["study", "rebooted", "--pulls", "1e6", "--out", str(tmp_path / "bad")]) == 2
