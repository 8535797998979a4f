"""``asrn reproduce``: a small-scale run of every figure, its data contract, its errors, its files,
and the pieces the figures are made of (the table, box filter, trap events, fig-5 border, CSV)."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from asrn.cli import main
from asrn.experiments.bandit import config, figures, measures, plot, published, tidy
from asrn.experiments.bandit.figures import FIGURES, NAMES

SMALL = ["--agents", "4", "--pulls", "200", "--grid", "3", "--seed", "1", "--no-progress"]

CONTRACT = {
    "fig1": ["pull", "agent", "reward_without", "reward_with"],
    "fig2": ["pull", "fraction_right_without", "fraction_right_with"],
    "fig3": ["pull", "loss_right_without", "loss_left_without", "loss_right_with", "loss_left_with"],
    "fig4": ["pull", "q_right", "q_left"],
    "fig5": ["sigma_left", "sigma_right", "agents", "n_right"],
    "fig5-asrn": ["sigma_left", "sigma_right", "agents", "n_right"],
}


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "results"
    assert main(["reproduce", "all", "--out", str(out), *SMALL]) == 0
    return out


def _header(path):
    with open(path, newline="") as fh:
        return next(csv.reader(fh))


def test_every_figure_writes_its_files_and_columns(small_run):
    for fig in NAMES:
        d = small_run / fig
        for name in (f"{fig}.png", f"{fig}.pdf", f"{fig}.csv", "summary.json"):
            assert (d / name).is_file(), f"{fig}/{name} missing"
        assert _header(d / f"{fig}.csv") == CONTRACT[fig]
    assert (small_run / "report.md").is_file() and (small_run / "report.html").is_file()
    assert (small_run / "fig5-asrn" / "fig5-beside.png").is_file()


def test_csv_shapes_and_summaries(small_run):
    fig1 = tidy.read_csv(small_run / "fig1" / "fig1.csv")
    assert len(fig1["pull"]) == 200 * 4 and set(fig1["agent"]) == {0, 1, 2, 3}
    fig2 = tidy.read_csv(small_run / "fig2" / "fig2.csv")
    assert len(fig2["pull"]) == 200
    assert np.all((fig2["fraction_right_with"] >= 0) & (fig2["fraction_right_with"] <= 1))
    s2 = json.loads((small_run / "fig2" / "summary.json").read_text())
    assert set(s2["final_fraction_right"]) == {"without_asrn", "with_asrn"} and s2["agents"] == 4
    s4 = json.loads((small_run / "fig4" / "summary.json").read_text())
    assert isinstance(s4["trap_entries"], list) and isinstance(s4["trap_exits"], list)
    fig5 = tidy.read_csv(small_run / "fig5" / "fig5.csv")
    assert len(fig5["n_right"]) == 9 and np.all(fig5["agents"] == 4)
    assert np.all((fig5["n_right"] >= 0) & (fig5["n_right"] <= 4))
    s5 = json.loads((small_run / "fig5" / "summary.json").read_text())
    assert len(s5["grid"]["sigma_left"]) == 3 and s5["wall_time_s"] > 0
    # The same agents with ASRN on: the fig5-asrn run must be the ASRN one.
    assert json.loads((small_run / "fig5-asrn" / "summary.json").read_text())["asrn"] is not None
    assert s5["asrn"] is None


def test_fig3_loss_is_nan_only_where_a_group_is_empty(small_run):
    fig2 = tidy.read_csv(small_run / "fig2" / "fig2.csv")
    fig3 = tidy.read_csv(small_run / "fig3" / "fig3.csv")
    for which in ("without", "with"):
        frac = fig2[f"fraction_right_{which}"]
        assert np.array_equal(np.isnan(fig3[f"loss_right_{which}"]), frac == 0)
        assert np.array_equal(np.isnan(fig3[f"loss_left_{which}"]), frac == 1)


def test_report_puts_published_beside_measured(small_run):
    md = (small_run / "report.md").read_text()
    for fig in NAMES:
        assert f"## {fig}" in md
    assert "| quantity | published | measured [95% CI] | consistent |" in md
    html = (small_run / "report.html").read_text()
    assert html.count('src="data:image/png;base64,') == len(NAMES) + 1  # and fig 5 beside fig5-asrn


def test_plots_redraw_from_saved_files(small_run, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(small_run, copy)
    for fig in NAMES:
        png = copy / fig / f"{fig}.png"
        png.unlink()
        FIGURES[fig].plot(copy / fig)
        assert png.is_file()


def test_existing_results_are_refused_unless_forced(small_run, capsys):
    assert main(["reproduce", "fig4", "--out", str(small_run), *SMALL]) == 2
    err = capsys.readouterr().err.strip()
    assert "--force" in err and len(err.splitlines()) == 1
    assert main(["reproduce", "fig4", "--out", str(small_run), "--force", *SMALL]) == 0


def test_same_seed_same_numbers(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for out in (a, b):
        assert main(["reproduce", "fig2", "fig5", "--out", str(out), *SMALL]) == 0
    for name in ("fig2/fig2.csv", "fig5/fig5.csv"):
        assert (a / name).read_text() == (b / name).read_text()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--agents", "0"], "--agents"),
        (["--agents", "many"], "--agents"),
        (["fig9"], "unknown figure"),
        (["--preset", "nope"], "unknown preset"),
        (["--seed", "-1"], "--seed"),
        (["--pulls", "50"], "--pulls"),
    ],
)
def test_bad_input_one_line_exit_2(tmp_path, capsys, argv, message):
    assert main(["reproduce", *argv, "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1 and "Traceback" not in err


def test_unwritable_out(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for out in (blocker, blocker / "sub"):
        assert main(["reproduce", "fig4", "--out", str(out), *SMALL]) == 2
        err = capsys.readouterr().err.strip()
        assert "--out" in err and len(err.splitlines()) == 1


# -- the pieces ------------------------------------------------------------------------------------


def test_presets_follow_spec_section_3():
    ref, paper = config.PRESETS["reference"], config.PRESETS["paper"]
    assert (ref.fig2.agents, ref.fig2.pulls, ref.fig2.arms.sigma_right, ref.fig2.box) == (100, 10000, 10.0, 300)
    assert (ref.fig1.arms.sigma_right, ref.fig1.learner.epsilon_decay, ref.fig1.box) == (8.0, 0.99, 300)
    assert (paper.fig1.arms.sigma_right, paper.fig1.learner.alpha, paper.fig1.learner.gamma) == (2.5, 0.05, 0.95)
    assert (paper.fig1.learner.epsilon_decay, paper.fig1.box, paper.fig2.arms.sigma_right) == (0.999, 50, 2.5)
    g = ref.fig5
    assert g.sigma_left[-1] == 9.8 and g.sigma_right[-1] == 19.6 and g.agent_steps == 1_250_000_000
    assert ref.fig2.asrn.calibration == 1000 and ref.fig4.learner.epsilon == 0.0
    small = ref.scaled(grid=5)
    assert small.fig5.sigma_left.tolist() == [0, 2, 4, 6, 8] and small.fig5.sigma_right[-1] == 16


def test_box_filter_valid_mode_and_nan():
    x = np.array([1.0, 2.0, 3.0, 4.0, np.nan, 6.0])
    y = plot.box_filter(x, 2)
    assert len(y) == 5
    np.testing.assert_allclose(y[:3], [1.5, 2.5, 3.5])
    assert np.isnan(y[3]) and np.isnan(y[4])


def test_trap_events_by_hand():
    # Initial Q prefers right; after pull 1 left is preferred (entry), after pull 3 right again (exit).
    q = np.array([[0, 10], [0, 5], [0, -1], [0, -1], [-2, -1], [-2, -1]], dtype=float)
    assert measures.trap_events(q) == ([1], [3])


def test_fig5_border_by_hand():
    sr = np.array([0.0, 1.0, 2.0, 3.0])
    assert measures.fig5_border(sr, np.array([1.0, 0.75, 0.25, 0.0])) == pytest.approx(1.5)
    assert measures.fig5_border(sr, np.array([0.2, 0.1, 0.0, 0.0])) == 0.0
    assert np.isnan(measures.fig5_border(sr, np.ones(4)))


def test_csv_round_trip(tmp_path):
    path = tmp_path / "x.csv"
    tidy.write_csv(path, {"a": np.array([1, 2]), "b": np.array([0.5, np.nan])})
    back = tidy.read_csv(path)
    np.testing.assert_array_equal(back["a"], [1, 2])
    assert back["b"][0] == 0.5 and np.isnan(back["b"][1])


def test_read_heatmap_recovers_a_drawn_grid(tmp_path):
    # Draw a known 50 x 50 grid with the fig-5 plot, then read it back from the PNG.
    rng = np.random.default_rng(0)
    counts = rng.integers(0, 51, size=(50, 50))
    d = tmp_path / "fig5"
    d.mkdir()
    sl, sr = np.arange(50) * 0.2, np.arange(50) * 0.4
    tidy.write_csv(
        d / "fig5.csv",
        {
            "sigma_left": np.repeat(sl, 50),
            "sigma_right": np.tile(sr, 50),
            "agents": np.full(2500, 50),
            "n_right": counts.ravel(),
        },
    )
    (d / "summary.json").write_text(
        json.dumps({"grid": {"sigma_left": sl.tolist(), "sigma_right": sr.tolist()}, "agents": 50, "asrn": None})
    )
    plot.plot_fig5(d)
    read = published.read_heatmap(d / "fig5.png", 50, 50, vmax=50)
    assert np.abs(read - counts).max() <= 0.5


# -- outputs (the command-line conventions) ---------------------------------------------------------


def test_the_files_written_are_the_planned_ones_and_recorded(small_run):
    written = {p.relative_to(small_run) for p in small_run.rglob("*") if p.is_file()}
    planned = set(figures.planned_files(list(NAMES)))
    assert planned == set(figures.planned_files(list(NAMES), small_run))
    assert written - {Path(".asrn-written.json")} == planned
    recorded = json.loads((small_run / ".asrn-written.json").read_text())["files"]
    assert {Path(k) for k in recorded} == planned


def test_a_file_asrn_did_not_write_is_never_replaced(tmp_path, capsys):
    out = tmp_path / "r"
    (out / "fig4").mkdir(parents=True)
    mine = out / "fig4" / "fig4.csv"
    mine.write_text("my own numbers\n")
    for extra in ([], ["--force"]):
        assert main(["reproduce", "fig4", "--out", str(out), *SMALL, *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert "fig4.csv" in err and "not written by asrn" in err and len(err.splitlines()) == 1
    assert mine.read_text() == "my own numbers\n" and not (out / "fig4" / "summary.json").exists()


def test_smoke_runs_every_figure_into_its_own_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["reproduce", "--smoke", "--no-progress"]) == 0
    summary = json.loads((tmp_path / "results-smoke" / "fig2" / "summary.json").read_text())
    assert (summary["agents"], summary["pulls"]) == (4, 200)
    assert all((tmp_path / "results-smoke" / f / "summary.json").is_file() for f in NAMES)
    assert not (tmp_path / "results").exists()


@pytest.mark.parametrize("seed", [str(2**63), "1.5"])
def test_seed_range(tmp_path, capsys, seed):
    assert main(["reproduce", "fig4", "--seed", seed, "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    assert "--seed must be an integer in [0, 2**63)" in capsys.readouterr().err


def test_the_table_of_figures():
    from asrn.experiments import reproduce

    assert reproduce.NAMES == NAMES == ("fig1", "fig2", "fig3", "fig4", "fig5", "fig5-asrn")
    assert FIGURES["fig2"].run is FIGURES["fig3"].run
    assert FIGURES["fig5"].run.seed(3).entropy == FIGURES["fig5-asrn"].run.seed(3).entropy  # the same agents
    assert len({f.run.seed_key for f in FIGURES.values()}) == 4
    ref = config.REFERENCE
    assert figures.total_steps(ref, ["fig2", "fig3"]) == 2 * 100 * 10000
    assert figures.total_steps(ref, list(NAMES)) == 2 * 10 * 2000 + 2 * 100 * 10000 + 1000 * 400 + 2 * 1_250_000_000
    assert "fig5-asrn/fig5-beside.png" not in {p.as_posix() for p in figures.planned_files(["fig5-asrn"])}
    assert "fig5-asrn/fig5-beside.png" in {p.as_posix() for p in figures.planned_files(["fig5", "fig5-asrn"])}


def test_fig5_beside_is_drawn_when_fig5_joins_an_earlier_fig5_asrn(tmp_path):
    out = tmp_path / "r"
    assert main(["reproduce", "fig5-asrn", "--out", str(out), *SMALL]) == 0
    assert not (out / "fig5-asrn" / "fig5-beside.png").exists()
    assert main(["reproduce", "fig5", "--out", str(out), "--force", *SMALL]) == 0
    assert (out / "fig5-asrn" / "fig5-beside.png").is_file()
    assert "fig5-asrn/fig5-beside.png" in json.loads((out / ".asrn-written.json").read_text())["files"]
