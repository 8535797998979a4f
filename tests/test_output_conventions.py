"""Where commands write and say they wrote: one --out convention (reproduce and study default under
results/), smoke runs marked, the top-level help's examples, and the example sweep specs shipped
with the package (asrn sweep --example)."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import pytest

from asrn.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]


def test_study_writes_under_results_by_default_and_a_rebooted_smoke_run_is_marked(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["study", "rebooted", "--smoke", "--agents", "4", "--pulls", "250"]) == 0
    out = tmp_path / "results-smoke" / "studies"
    assert (
        capsys.readouterr()
        .out.strip()
        .splitlines()[-1]
        .startswith(
            f"wrote {Path('results-smoke/studies/report.md')} and {Path('results-smoke/studies/report.html')} in "
        )
    )
    assert json.loads((out / "rebooted" / "summary.json").read_text())["smoke"] is True
    report = (out / "report.md").read_text()
    assert report.index("## Smoke run") < report.index("## rebooted") and "**This is a smoke run**" in report
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results-smoke"]  # nothing else written


def test_a_full_rebooted_summary_is_not_marked_smoke(tmp_path):
    from asrn._io import OutputDir
    from asrn.experiments.studies.rebooted import run_rebooted

    summary = run_rebooted(OutputDir(tmp_path, force=True), agents=2, pulls=250, progress=lambda s: None)
    assert summary["smoke"] is False


def test_study_and_reproduce_share_the_out_convention():
    parser = build_parser()
    study = parser.parse_args(["study", "all"])
    reproduce = parser.parse_args(["reproduce", "all"])
    assert study.out is None and reproduce.out is None  # each falls back to its folder under results/
    helps = {
        name: next(a.help for a in sub._actions if "--out" in a.option_strings)
        for name, sub in parser._subparsers._group_actions[0].choices.items()
        if name in ("study", "reproduce")
    }
    assert "results/studies" in helps["study"] and "results-smoke/studies with --smoke" in helps["study"]
    assert "results" in helps["reproduce"]
    assert main(["study", "all", "--out", " "]) == 2


def test_the_top_level_help_has_examples_that_parse(capsys):
    parser = build_parser()
    assert "examples:" in parser.epilog
    lines = [ln.strip().split("  #")[0].strip() for ln in parser.epilog.splitlines()]
    examples = [ln for ln in lines if ln.startswith("asrn ") and "COMMAND" not in ln]
    assert len(examples) >= 5
    for line in examples:
        build_parser().parse_args(shlex.split(line)[1:])  # SystemExit (a test failure) if it does not parse
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "asrn sweep --example fig5-small  " in capsys.readouterr().out


def test_the_example_sweep_specs_are_listed_printed_and_run(tmp_path, capsys):
    from asrn.sweep.examples import example_dir, example_names
    from asrn.sweep.spec import load_spec

    names = sorted(p.stem for p in (ROOT / "examples" / "sweeps").glob("*.toml"))
    assert example_names() == names and example_dir() is not None
    assert main(["sweep", "--example"]) == 0
    listed = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0] for line in listed] == names
    assert listed[names.index("fig5-small")] == (
        "fig5-small: A tenth of fig 5 in each direction: the Boring Areas Trap over the noise of both arms, no ASRN."
    )
    assert main(["sweep", "--example", "fig5-small"]) == 0
    text = capsys.readouterr().out
    assert text == (ROOT / "examples" / "sweeps" / "fig5-small.toml").read_text()
    spec_path = tmp_path / "fig5-small.toml"
    spec_path.write_text(text)
    assert load_spec(spec_path).experiment == "bandit"
    assert main(["sweep", str(spec_path), "--out", str(tmp_path / "sweep"), "--dry-run"]) == 0
    assert main(["sweep", "--example", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no example sweep spec 'nope'; choose from asrn-bins, broken-arm" in err


def test_drive_says_where_it_wrote():
    from asrn.experiments.drive.cli import wrote_line

    files = "episodes.csv, evaluations.csv, summary.json, summary.md, drive.png, drive-seeds.png"
    assert wrote_line(Path("runs/drive")) == f"asrn drive: wrote {files} in runs/drive; the runs in runs/drive/runs/"
    assert wrote_line(Path("runs/drive"), report_only=True) == f"asrn drive: wrote {files} in runs/drive"
