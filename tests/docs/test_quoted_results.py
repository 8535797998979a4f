"""The numbers the README and the guide quote are the numbers of the committed results they cite.

Each expected text is formatted here from the ``summary.json`` of a committed results folder under
``docs/results/`` (the studies, rebooted ASRN at T = 10^6 and 10^5, the consultant per learner and
its DQN controls, the ten-seed drive) and looked for in the page that quotes it, whitespace
normalised (a quoted number may wrap across lines). A rerun that changes a result, or an edit that
changes a quoted number, fails here until the two agree again. The numbers the reproduce page
quotes for `make reproduce`'s own sample sizes are not committed: the last test reruns them.
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "docs" / "results"


@cache
def page(name: str) -> str:
    """A page's text with every run of whitespace made one space."""
    path = ROOT / "README.md" if name == "README" else ROOT / "docs" / "guide" / f"{name}.md"
    return " ".join(path.read_text(encoding="utf-8").split())


@cache
def summary(folder: str) -> dict:
    return json.loads((RESULTS / folder / "summary.json").read_text(encoding="utf-8"))


def est(e: dict, digits: int = 3) -> str:
    """An estimate as the docs write it: ``value [low, high]``."""
    return f"{e['value']:.{digits}f} [{e['low']:.{digits}f}, {e['high']:.{digits}f}]"


def _rows(study: str) -> list[dict]:
    return summary(f"studies/{study}")["rows"]


def _study_row(study: str, **match) -> dict:
    (row,) = [r for r in _rows(study) if all(r.get(k) == v for k, v in match.items())]
    return row


def _rebooted(folder: str = "studies/rebooted") -> dict[str, dict]:
    return {r["condition"]: r for r in summary(folder)["rows"]}


def _comparison(folder: str, x: str, y: str) -> dict:
    (c,) = [c for c in summary(folder)["comparisons"] if (c["x"], c["y"]) == (x, y)]
    return c


# -- the studies --------------------------------------------------------------------------------


@pytest.mark.parametrize("study", ["many-boring", "long-games", "changing"])
def test_every_study_row_is_in_the_studies_page(study):
    missing = [r["strategy"] for r in _rows(study) if est(r["fraction_best"]) not in page("studies")]
    assert not missing, f"{study}: rows whose fraction is not on the studies page: {missing}"


def test_the_readme_studies_table():
    arms = {
        (k, a): est(_study_row("many-boring", boring_arms=k, asrn=a)["fraction_best"]) for k in (3, 9) for a in (0, 1)
    }
    assert f"| {arms[3, 0]} / {arms[9, 0]} | {arms[3, 1]} / {arms[9, 1]} |" in page("README")
    long = {
        k: est(_study_row("long-games", pulls=10**6, calibration=k, refit="frozen" if k else "none")["fraction_best"])
        for k in (None, 10**5, 1000)
    }
    assert f"| {long[None]} | {long[10**5]} / {long[1000]} |" in page("README")
    swap = {r["refit"]: est(r["fraction_best"]) for r in _rows("changing") if r["scenario"] == "swap"}
    assert f"| {swap['none']} | {swap['frozen']}; window refit {swap['window']} |" in page("README")


# -- rebooted ASRN --------------------------------------------------------------------------------


@pytest.mark.parametrize("folder", ["studies/rebooted", "studies/rebooted/t1e5"])
def test_every_rebooted_condition_and_scan_point_is_in_the_rebooted_page(folder):
    scan = {s["condition"] for s in summary(folder)["calibration_scan"]}
    for condition, row in _rebooted(folder).items():
        shown = est(row["good_share"])
        if condition in scan and condition not in ("asrn", "asrn-early"):
            assert shown in page("rebooted"), f"{folder} scan point {condition}: {shown}"
        else:
            assert f"| {condition} | {shown} |" in page("rebooted"), f"{folder} {condition}: {shown}"


def test_every_paired_comparison_is_in_the_rebooted_page():
    lines = (ROOT / "docs" / "guide" / "rebooted.md").read_text(encoding="utf-8").splitlines()
    for c in summary("studies/rebooted")["comparisons"]:
        at_1e5 = _comparison("studies/rebooted/t1e5", c["x"], c["y"])
        (row,) = [line for line in lines if line.startswith(f"| {c['x']} - {c['y']} |")]
        assert f"| {est(c['mean_difference'])} | {est(at_1e5['mean_difference'])}" in row, row


def test_the_readme_rebooted_paragraph():
    big, small = _rebooted(), _rebooted("studies/rebooted/t1e5")
    text = page("README")
    assert f"frozen ASRN calibrated on a tenth of the game {est(big['asrn']['good_share'])}" in text
    reboots = sorted(big[c]["good_share"]["value"] for c in ("rasrn", "rasrn-eps", "rasrn-eps-alpha"))
    assert f"its reboots {reboots[0]:.3f}-{reboots[-1]:.3f}" in text
    assert f"plain exploration without ASRN {big['exploration']['good_share']['value']:.3f}" in text
    assert f"(K = 1000) reaches {est(big['asrn-early']['good_share'])}" in text
    early = [
        big[s["condition"]]["good_share"]["value"]
        for s in summary("studies/rebooted")["calibration_scan"]
        if s["calibration"] <= 10**4
    ]
    assert f"stays at {min(early):.3f}-{max(early):.3f} for any K up to 10^4" in text
    assert f"reach {big['reboot-eps-alpha-nonoise']['good_share']['value']:.3f} with no noise" in text
    beat = _comparison("studies/rebooted/t1e5", "rasrn-eps-alpha", "asrn-early")
    assert beat["verdict"] == "higher" and f"by {beat['mean_difference']['value']:.3f}" in text
    assert small["rasrn-eps-alpha"]["good_share"]["value"] > small["asrn-early"]["good_share"]["value"]


# -- the consultant -------------------------------------------------------------------------------


def _consultant_row(folder: str, variant: str) -> str:
    v = summary(folder)["variants"][variant]
    s = v["success_fraction"]
    poi = summary(folder)["variants"]["asrn"].get("probability_of_improvement", {}).get(variant)
    return (
        f"| {variant} | {v['successes']}/{v['n_seeds']} = {s['value']:.2f} | [{s['low']:.2f}, {s['high']:.2f}] "
        f"| {est(v['score_iqm'], 2)} | {v['td_boring_final_mean']:.2f} | {v['td_interesting_final_mean']:.2f} "
        f"| {est(poi, 2) if poi else '-'} |"
    )


CONSULTANT = [
    (folder, variant)
    for folder in ("consultant-dqn", "consultant-ppo", "consultant-a2c", "consultant-td3", "consultant-sac")
    for variant in ("none", "uniform", "asrn")
] + [("consultant-controls", v) for v in ("none", "uniform", "uniform-matched", "normalized", "qrdqn", "asrn")]


@pytest.mark.parametrize(("folder", "variant"), CONSULTANT)
def test_every_consultant_row_is_in_the_consultant_page(folder, variant):
    assert _consultant_row(folder, variant) in page("consultant")


def test_the_readme_consultant_table_and_on_policy_scores():
    controls = summary("consultant-controls")["variants"]
    poi = controls["asrn"]["probability_of_improvement"]
    for variant in ("none", "uniform-matched", "qrdqn", "asrn"):
        v, s = controls[variant], controls[variant]["success_fraction"]
        cells = (
            f"{v['successes']}/{v['n_seeds']} [{s['low']:.2f}, {s['high']:.2f}] | {est(v['score_iqm'], 2)} "
            f"| {est(poi[variant], 2) if variant in poi else '-'} |"
        )
        assert cells in page("README"), cells
    iqm = {
        a: {k: v["score_iqm"]["value"] for k, v in summary(f"consultant-{a}")["variants"].items()}
        for a in ("ppo", "a2c")
    }
    assert f"PPO's score {iqm['ppo']['none']:.2f} to {iqm['ppo']['asrn']:.2f}" in page("README")
    assert f"A2C's {iqm['a2c']['none']:.2f} to {iqm['a2c']['asrn']:.2f}" in page("README")


# -- the drive ------------------------------------------------------------------------------------


@pytest.mark.parametrize("variant", ["none", "uniform-matched", "asrn"])
def test_the_drive_table_and_the_readme_drive_line(variant):
    v = summary("drive-10seeds")["variants"][variant]
    poi = summary("drive-10seeds")["variants"]["asrn"]["probability_of_improvement"].get(variant)
    row = (
        f"| {variant} | {v['n_seeds']} | {est(v['eval_mean_seconds'], 1)} | {est(v['final_metric'], 1)} "
        f"| {est(v['tail_mean_seconds'], 1)} | {est(v['tail_crash_fraction'], 2)} | {est(poi, 2) if poi else '-'} |"
    )
    assert row in page("drive")
    assert f"{variant} {est(v['eval_mean_seconds'], 1)}" in page("README")
    if variant == "none":
        assert f"P(asrn > none) = {est(poi, 2)}" in page("README")


# -- the suite ------------------------------------------------------------------------------------


def test_the_suite_page_holds_the_committed_suite_tables():
    """Every table row of the committed ``suite/summary.md`` (aggregate, per task, validation) is in
    the suite page as the report wrote it."""
    rows = [line for line in (RESULTS / "suite" / "summary.md").read_text(encoding="utf-8").splitlines()]
    rows = [" ".join(line.split()) for line in rows if line.startswith("| ") and not line.startswith("|---")]
    assert len(rows) > 5
    missing = [r for r in rows if r not in page("suite")]
    assert not missing, missing[:3]


def test_the_readme_suite_table():
    """The README's suite table: per algorithm, the aggregate IQMs, the probabilities of improvement
    and the verdict counts of the committed suite, per-task intervals' and Holm-adjusted."""
    agg = summary("suite")["aggregate"]
    for algo, a in agg.items():
        counts = [
            " / ".join(str(a[key][c][k]) for k in ("helps", "hurts", "unresolved", "no difference"))
            for key in ("verdicts", "verdicts_holm")
            for c in ("asrn - none", "asrn - uniform-matched")
        ]
        row = (
            f"| {algo.upper()} | {len(a['tasks'])} | {est(a['iqm']['none'], 2)} | {est(a['iqm']['asrn'], 2)} | "
            f"{est(a['iqm']['uniform-matched'], 2)} | {est(a['p_improvement']['asrn > none'], 2)} | "
            f"{est(a['p_improvement']['asrn > uniform-matched'], 2)} | " + " | ".join(counts) + " |"
        )
        assert row in page("README"), row


def test_every_quoted_folder_is_committed():
    folders = {f for f, _ in CONSULTANT} | {"drive-10seeds", "studies/rebooted/t1e5"}
    folders |= {f"studies/{s}" for s in ("many-boring", "long-games", "changing", "rebooted")} | {"suite"}
    assert all((RESULTS / f / "summary.json").is_file() for f in folders)
    assert not any(summary(f).get("smoke") or summary(f).get("meta", {}).get("smoke") for f in folders)  # full runs


# -- the paper's own sample sizes (not committed: rerun here, a few seconds) ----------------------


@pytest.mark.slow
def test_the_reproduce_page_quotes_make_reproduce_at_the_papers_sizes(tmp_path, capsys):
    from asrn.cli import main

    assert main(["reproduce", "fig1", "fig2", "--out", str(tmp_path), "--no-progress"]) == 0
    capsys.readouterr()
    fig1 = json.loads((tmp_path / "fig1" / "summary.json").read_text())["fraction_at_zero_reward_end"]
    fig2 = json.loads((tmp_path / "fig2" / "summary.json").read_text())["final_fraction_right_ci"]
    text = page("reproduce")
    without = fig1["without_asrn"]
    assert f"fig 1 {est(without)} agents at reward 0 without ASRN ({without['successes']} of {without['n']})" in text
    assert f"and {est(fig1['with_asrn'])} with it" in text
    assert f"of {est(fig2['without_asrn'])} without ASRN and {est(fig2['with_asrn'])} with it" in text
