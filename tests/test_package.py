"""The installed package: light core imports, the command line."""

from __future__ import annotations

import subprocess
import sys

import asrn
from asrn.cli import main


def test_core_import_stays_light():
    code = (
        "import sys, asrn, asrn.envs, asrn.learners, asrn.cli, asrn.stats; asrn.cli.build_parser();"
        "heavy = [m for m in ('torch', 'stable_baselines3', 'ray', 'highway_env') if m in sys.modules];"
        "print(','.join(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_version_and_help(capsys):
    for argv in (["--version"], ["--help"]):
        try:
            main(argv)
        except SystemExit as exc:
            assert exc.code == 0
    out = capsys.readouterr().out
    assert f"asrn {asrn.__version__}" in out and "usage: asrn" in out


def test_no_command_prints_help(capsys):
    assert main([]) == 0
    assert "usage: asrn" in capsys.readouterr().out


def test_demo_runs_and_bad_input_exits_2(capsys):
    assert main(["demo", "--agents", "20", "--pulls", "300"]) == 0
    assert "with ASRN" in capsys.readouterr().out
    assert main(["demo", "--agents", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "agents must be an integer >= 1" in err


def test_release_files_agree_with_the_package():
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    meta = tomllib.loads((root / "pyproject.toml").read_text())
    assert meta["build-system"]["requires"] == ["setuptools>=77"]  # older setuptools cannot read license = "MIT"
    project = meta["project"]
    assert project["license"] == "MIT" and project["license-files"] == ["LICENSE"]
    assert (root / "LICENSE").read_text().startswith("MIT License")
    assert project["authors"] and project["classifiers"] and project["urls"]
    citation = (root / "CITATION.cff").read_text()
    assert f"version: {asrn.__version__}\n" in citation and "license: MIT" in citation
    assert "preferred-citation:" in citation and "arXiv:1905.10144" in citation
    changelog = (root / "CHANGELOG.md").read_text()
    assert "## [Unreleased]" in changelog and f"## [{asrn.__version__}]" in changelog
