"""Fig 2 as the text describes it (pulls, the fraction choosing the interesting arm, Wilson bands),
and the reproduce report's wall times with the compile apart from the runs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from asrn.cli import main
from asrn.experiments.bandit import plot
from asrn.experiments.bandit.report import wall_time_lines
from asrn.stats import wilson_interval


def test_wilson_band_is_the_wilson_interval_of_each_point():
    n = 100
    counts = np.array([0, 1, 37, 50, 99, 100])
    low, high = plot.wilson_band(counts / n, n)
    for c, lo, hi in zip(counts, low, high, strict=True):
        expected = wilson_interval(int(c), n)
        assert lo == pytest.approx(expected.low, abs=1e-12) and hi == pytest.approx(expected.high, abs=1e-12)
    assert low[0] == 0.0 and high[-1] == 1.0
    low, high = plot.wilson_band(np.array([np.nan, 0.5]), 10)
    assert np.isnan(low[0]) and np.isnan(high[0]) and low[1] < 0.5 < high[1]


@pytest.fixture(scope="module")
def fig2_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig2") / "results"
    argv = ["reproduce", "fig2", "--agents", "12", "--pulls", "400", "--no-progress", "--out", str(out)]
    assert main(argv) == 0
    return out


def test_fig2_has_the_texts_axes_and_a_band_per_curve(fig2_run, monkeypatch):
    drawn = {}

    def keep(fig, fig_dir, name):
        drawn["fig"] = fig
        return []

    monkeypatch.setattr(plot, "_save", keep)
    plot.plot_fig2(fig2_run / "fig2")
    (ax,) = drawn["fig"].axes
    assert ax.get_xlabel() == "pull" and ax.get_ylabel() == "fraction choosing the interesting arm"
    labels = ax.get_legend_handles_labels()[1]
    assert labels == ["without ASRN", "with ASRN", "Wilson 95% interval, 12 agents"]
    bands = [c for c in ax.collections if len(c.get_paths()) and len(c.get_paths()[0].vertices)]
    assert len(bands) == 2
    summary = json.loads((fig2_run / "fig2" / "summary.json").read_text())
    k = summary["box"]
    x = ax.lines[0].get_xdata()
    assert x[0] == k - 1 and x[-1] == 399  # a smoothed point sits at the last pull of its window
    for line, band in zip(ax.lines, bands, strict=True):  # each band holds its curve
        y = np.asarray(line.get_ydata())
        ys = band.get_paths()[0].vertices[:, 1]
        assert ys.min() <= y.min() + 1e-12 and ys.max() >= y.max() - 1e-12


def test_the_report_and_the_command_give_the_compile_apart(fig2_run, capsys):
    wall = json.loads((fig2_run / "reproduce.json").read_text())["wall_time_s"]
    assert list(wall) == ["compile", "fig2+fig3", "total"]
    assert wall["total"] >= wall["compile"] + wall["fig2+fig3"] - 1e-9
    report = (fig2_run / "report.md").read_text()
    assert f"- compile: {wall['compile']:.1f} s (the simulator's kernels" in report
    running = wall["total"] - wall["compile"]
    assert f"- total: {wall['total']:.1f} s ({wall['compile']:.1f} s compile, {running:.1f} s running)" in report
    lines = wall_time_lines({"compile": 130.0, "fig1": 20.0, "total": 195.5})
    assert lines == [
        "- compile: 130.0 s (the simulator's kernels: compiled, or loaded from numba's cache)",
        "- fig1: 20.0 s",
        "- total: 195.5 s (130.0 s compile, 65.5 s running)",
    ]
    assert wall_time_lines({"fig1": 2.0, "total": 3.0}) == ["- fig1: 2.0 s", "- total: 3.0 s"]  # an older record


def test_the_command_says_the_compile_apart(tmp_path, capsys):
    argv = ["reproduce", "fig2", "--agents", "4", "--pulls", "200", "--no-progress", "--out", str(tmp_path / "r")]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert out.startswith("asrn reproduce: fig2 in ") and " s compile, " in out and " s running) -> " in out
