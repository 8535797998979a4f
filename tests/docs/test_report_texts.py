"""What the reports tell a reader: a "no" says why, a smoke run says it is one, the HTML renders
the Markdown it shares with report.md."""

from __future__ import annotations

from asrn.cli import main
from asrn.experiments.bandit.published import Outcome
from asrn.experiments.bandit.report import outcome_row
from asrn.reporting import Section, write_report


def test_a_no_says_why():
    outcome = Outcome("fraction", "about 0.8", (0.7, 0.9), lambda s: s["x"])
    low = outcome_row(outcome, {"x": {"value": 0.2, "low": 0.1, "high": 0.3}})
    high = outcome_row(outcome, {"x": {"value": 0.99, "low": 0.95, "high": 1.0}})
    fine = outcome_row(outcome, {"x": {"value": 0.8, "low": 0.75, "high": 0.85}})
    assert low["consistent"].startswith("no: ") and "below the published range [0.700, 0.900]" in low["consistent"]
    assert "above" in high["consistent"]
    assert fine["consistent"] == "yes"


def test_smoke_report_says_it_is_smoke_and_renders_markdown(tmp_path, capsys):
    assert main(["reproduce", "fig2", "--smoke", "--out", str(tmp_path / "r")]) == 0
    capsys.readouterr()
    md = (tmp_path / "r" / "report.md").read_text()
    html = (tmp_path / "r" / "report.html").read_text()
    assert "## Smoke run" in md and "This is a smoke run" in md
    assert "<strong>This is a smoke run</strong>" in html and "<code>--smoke</code>" in html
    assert "`" not in html


def test_html_report_renders_inline_markdown_and_keeps_code_literal(tmp_path):
    sections = [Section("A `name`", text="**bold**, *em*, `<b>*not em*</b>`, 2 * 3 * 4", table=[{"k": "`v|w`"}])]
    _, html_path = write_report(tmp_path, "T `x`", sections)
    page = html_path.read_text()
    assert "<h1>T <code>x</code></h1>" in page and "<title>T x</title>" in page
    assert "<strong>bold</strong>, <em>em</em>, <code>&lt;b&gt;*not em*&lt;/b&gt;</code>, 2 * 3 * 4" in page
    assert "<td><code>v|w</code></td>" in page and "`" not in page


def test_study_smoke_report_says_it_is_smoke(tmp_path, capsys):
    assert main(["study", "many-boring", "--smoke", "--out", str(tmp_path / "s")]) == 0
    capsys.readouterr()
    md = (tmp_path / "s" / "report.md").read_text()
    assert md.index("## Smoke run") < md.index("## many-boring") and "This is a smoke run" in md
    assert "<strong>This is a smoke run</strong>" in (tmp_path / "s" / "report.html").read_text()


def test_sweep_report_marks_a_resumed_sweep(tmp_path, capsys):
    spec = tmp_path / "probe.toml"
    spec.write_text(
        'experiment = "probe"\nname = "p"\nseeds = { start = 0, count = 4 }\n'
        "[params]\nfail_seed = 3\n[grid]\nscale = [1.0, 2.0]\n"
    )
    out = tmp_path / "s"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--no-progress"]) == 1  # seed 3 fails
    assert main(["report", str(out)]) == 0
    assert "Resumed" not in (out / "report" / "report.md").read_text()
    capsys.readouterr()
    # the failed units are rerun by a second pass, the six finished ones kept
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--no-progress", "--resume"]) == 1
    assert "8 units: 6 already finished, 2 run (resumed;" in capsys.readouterr().out
    assert main(["report", str(out), "--force"]) == 0
    md = (out / "report" / "report.md").read_text()
    assert "**Resumed**" in md and "6 units kept from an earlier pass, 2 run by a later one" in md
    assert "<strong>Resumed</strong>" in (out / "report" / "report.html").read_text()
