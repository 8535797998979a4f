"""`asrn report`: per-cell statistics over seeds agree with the stats module on the table's numbers."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from asrn.cli import main
from asrn.stats import bootstrap_ci, iqm_ci, median_ci, wilson_interval
from asrn.sweep import read_results, run_sweep


def _summary(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _pick(summary, metric, cell, statistic):
    (row,) = [r for r in summary if r["metric"] == metric and r["cell"] == str(cell) and r["statistic"] == statistic]
    return float(row["value"]), float(row["low"]), float(row["high"])


@pytest.fixture(scope="module")
def probe_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("probe") / "sweep"
    spec = {"experiment": "probe", "seeds": {"count": 8}, "params": {"fail_seed": 7}, "grid": {"loc": [0, 1, 3]}}
    run_sweep(spec, out, workers=1, progress=False)
    return out


def test_report_numbers_match_stats(probe_sweep, capsys):
    assert main(["report", str(probe_sweep), "--resamples", "500"]) == 0
    assert "report.html" in capsys.readouterr().out
    report = probe_sweep / "report"
    for name in ("report.md", "report.html", "summary.csv", "mean.png", "first.png", "positive.png"):
        assert (report / name).is_file(), name
    rows, _ = read_results(probe_sweep)
    summary = _summary(report / "summary.csv")
    for cell in range(3):
        ok = [r for r in rows if r["cell"] == cell and r["status"] == "ok"]
        assert len(ok) == 7  # seed 7 failed in every cell
        x = np.array([r["mean"] for r in ok])
        for stat, fn in (("mean", bootstrap_ci), ("median", median_ci), ("iqm", iqm_ci)):
            kwargs = {"n_resamples": 500, "seed": 0}
            ref = fn(x, np.mean, **kwargs) if fn is bootstrap_ci else fn(x, **kwargs)
            assert _pick(summary, "mean", cell, stat) == (ref.value, ref.low, ref.high)
        k = sum(r["positive"] for r in ok)
        ref = wilson_interval(k, 7)
        assert _pick(summary, "positive", cell, "fraction") == (ref.value, ref.low, ref.high)
    text = (report / "report.md").read_text()
    assert "## Failed units" in text and "RuntimeError: probe asked to fail on seed 7" in text
    assert "24 units: 21 finished, 3 failed" in text


def test_report_2d_pooled_wilson_and_stratified_iqm(tmp_path):
    spec = {
        "experiment": "bandit",
        "seeds": [0, 1, 2],
        "params": {"agents": 10, "pulls": 300, "engine": "numpy"},
        "grid": {"sigma_right": [1.0, 10.0], "asrn": [False, True]},
    }
    run_sweep(spec, tmp_path / "s", workers=1, progress=False)
    assert main(["report", str(tmp_path / "s"), "--out", str(tmp_path / "r"), "--resamples", "300"]) == 0
    assert (tmp_path / "r" / "n_right.png").is_file()
    rows, _ = read_results(tmp_path / "s")
    summary = _summary(tmp_path / "r" / "summary.csv")
    for cell in range(4):
        mine = [r for r in rows if r["cell"] == cell]
        ref = wilson_interval(sum(r["n_right"] for r in mine), sum(r["n_agents"] for r in mine))
        assert _pick(summary, "n_right", cell, "fraction") == (ref.value, ref.low, ref.high)
    # The cells are different settings: no statistic pooled across them.
    text = (tmp_path / "r" / "report.md").read_text()
    assert "over all cells" not in text and "no number is pooled across them" in text


def test_report_html_renders_markdown_and_categorical_axis_as_points(tmp_path, monkeypatch):
    spec = {
        "experiment": "bandit",
        "name": "on-off",
        "seeds": [0, 1],
        "params": {"agents": 10, "pulls": 300, "engine": "numpy"},
        "grid": {"asrn": [False, True]},
    }
    run_sweep(spec, tmp_path / "s", workers=1, progress=False)
    assert main(["report", str(tmp_path / "s"), "--out", str(tmp_path / "r"), "--resamples", "100"]) == 0
    page = (tmp_path / "r" / "report.html").read_text()
    assert "`" not in page  # every code span of the Markdown is rendered
    assert "<code>on-off</code>" in page and "<code>bandit</code>" in page
    assert "smoke sweep" not in page
    from matplotlib.axes import Axes

    from asrn.sweep.report import plot_line, summarise

    rows, types = read_results(tmp_path / "s")
    summary = next(s for s in summarise(rows, types, ["asrn"]) if s.name == "q_right_mean")
    calls = []
    for name in ("plot", "fill_between", "errorbar"):
        method = getattr(Axes, name)
        monkeypatch.setattr(Axes, name, lambda self, *a, _n=name, _m=method, **k: calls.append(_n) or _m(self, *a, **k))
    plot_line(summary, "asrn", tmp_path / "x.png")
    # on/off as two points with interval bars: no band, and no line drawn between them
    assert calls[0] == "errorbar" and "fill_between" not in calls


def test_report_refuses_unfinished_dir(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert "not a sweep directory" in capsys.readouterr().err
