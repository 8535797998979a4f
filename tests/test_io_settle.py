"""A command that stops between claiming a path and writing it leaves no pending entry behind:
the command line settles every folder a command opened, however the command ends."""

from __future__ import annotations

import argparse
import json

import pytest

from asrn import cli
from asrn._io import WRITTEN_LIST, OutputDir, UsageError, settling_outputs


def _pending_names(folder) -> list[str]:
    files = json.loads((folder / WRITTEN_LIST).read_text())["files"]
    return sorted(name for name, entry in files.items() if "sha256" not in entry)


def _parser_with(func):
    parser = argparse.ArgumentParser(prog="asrn")
    sub = parser.add_subparsers(dest="command")
    sub.add_parser("probe").set_defaults(func=func)
    return parser


@pytest.mark.parametrize("ending", ["error", "interrupt", "success"])
def test_the_command_line_settles_what_a_command_claimed(tmp_path, monkeypatch, ending):
    def command(args):
        out = OutputDir(tmp_path, force=True)
        out.claim("written.csv", "never.csv")
        (tmp_path / "written.csv").write_text("a\n")
        assert _pending_names(tmp_path) == ["never.csv", "written.csv"]  # write-ahead
        if ending == "error":
            raise UsageError("stopped between a claim and its write")
        if ending == "interrupt":
            raise KeyboardInterrupt
        return 0

    monkeypatch.setattr(cli, "build_parser", lambda: _parser_with(command))
    status = cli.main(["probe"])
    assert status == {"error": 2, "interrupt": 130, "success": 0}[ending]
    files = json.loads((tmp_path / WRITTEN_LIST).read_text())["files"]
    assert sorted(files) == ["written.csv"]
    assert "sha256" in files["written.csv"]


def test_outside_a_command_nothing_is_collected(tmp_path):
    out = OutputDir(tmp_path)
    out.claim("x.csv")
    with settling_outputs():
        pass  # the folder was opened before the block: not settled by it
    assert _pending_names(tmp_path) == ["x.csv"]
    with settling_outputs():
        inner = OutputDir(tmp_path / "inner")
        inner.claim("y.csv")
    assert not (tmp_path / "inner" / WRITTEN_LIST).exists() or _pending_names(tmp_path / "inner") == []
