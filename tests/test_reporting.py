"""The report writer: Markdown links, self-contained HTML, escaping, estimate formatting."""

from __future__ import annotations

import base64
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pytest

from asrn.reporting import Section, format_estimate, write_report
from asrn.stats import Estimate, wilson_interval


def _figure(path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(2, 2))
    ax.plot([0, 1], [0, 1])
    fig.savefig(path)
    plt.close(fig)
    return path


def test_format_estimate():
    assert format_estimate(Estimate(0.805, 0.78, 0.8291, "wilson")) == "0.805 [0.780, 0.829]"
    assert format_estimate(Estimate(1.5, 1.25, 1.75, "x"), digits=1) == "1.5 [1.2, 1.8]"
    assert format_estimate(Estimate(float("nan"), float("nan"), float("nan"), "x")) == "n/a"
    assert format_estimate(wilson_interval(0, 100)).startswith("0.000 [0.000, 0.03")


def test_write_report_markdown_and_html(tmp_path):
    (tmp_path / "fig2").mkdir()
    png = _figure(tmp_path / "fig2" / "fig2.png")
    pdf = _figure(tmp_path / "fig2" / "fig2.pdf")
    sections = [
        Section(
            title="Fig 2 <trap>",
            text="First & only paragraph.\n\n- item one\n- item <two>",
            figures=[png, pdf],
            table=[{"quantity": "a|b", "published": "0.00"}, {"quantity": "c", "measured": "0.8"}],
        ),
        Section(title="Empty"),
    ]
    md, html_path = write_report(tmp_path, "Report & title", sections)
    assert md == tmp_path / "report.md" and html_path == tmp_path / "report.html"
    text = md.read_text()
    assert "![fig2](fig2/fig2.png)" in text
    assert "[fig2.pdf](fig2/fig2.pdf)" in text
    assert "| quantity | published | measured |" in text
    assert "| a\\|b | 0.00 |  |" in text
    page = html_path.read_text()
    assert base64.b64encode(png.read_bytes()).decode("ascii") in page
    assert "Fig 2 &lt;trap&gt;" in page and "Report &amp; title" in page
    assert "<li>item &lt;two&gt;</li>" in page
    assert "<th>measured</th>" in page and "<td>0.8</td>" in page
    assert "<trap>" not in page


def test_missing_figure_is_refused_before_writing(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        write_report(tmp_path, "t", [Section("s", figures=[tmp_path / "nope.png"])])
    assert not (tmp_path / "report.md").exists()


def test_files_go_through_the_io_leaf(tmp_path):
    import asrn._io
    import asrn.reporting

    assert asrn.reporting.save_figure is asrn._io.save_figure
    png = asrn.reporting.save_figure(plt.subplots(figsize=(1, 1))[0], tmp_path / "f.png")
    write_report(tmp_path, "t", [Section("s", text="x", figures=[png])])
    write_report(tmp_path, "t", [Section("s", text="y", figures=[png])])  # replaces, leaves no temporary file
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.png", "report.html", "report.md"]
    assert "y" in (tmp_path / "report.md").read_text().splitlines()
