"""Helpers shared by the hardening tests: small probe sweeps run in-process, and a command-line
runner that checks the one-line, no-traceback contract of every failure."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

from asrn.cli import main
from asrn.sweep import backends

PROBE = """
experiment = "probe"
name = "probe-small"
seeds = [0, 1, 2]
[params]
draws = 5
[grid]
loc = [0.0, 1.0]
"""


def run_in_process(monkeypatch) -> None:
    """Run sweep units in this process (the backends themselves are tested in tests/sweep/test_sweep.py)."""

    def local(experiment, units, workers, *workdir):
        for unit in units:
            yield unit, backends.execute_unit(experiment, unit.params, unit.seed, unit.spawn_key, *workdir)

    monkeypatch.setattr(backends, "local", local)


def probe_sweep(tmp_path: Path, text: str = PROBE, name: str = "sweep", expect: int = 0) -> Path:
    spec = tmp_path / f"{name}.toml"
    spec.write_text(text)
    out = tmp_path / name
    code, _, err = cli(["sweep", str(spec), "--out", str(out), "--no-progress"])
    assert code == expect, err
    return out


def cli(argv: list[str]) -> tuple[int, str, str]:
    """Run ``asrn ARGV`` in this process: (exit status, stdout, stderr).

    A failure must be one line on stderr without a traceback; argparse's own usage errors (two
    lines: usage, then the error) are allowed their usage line.
    """
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as stop:
            code = stop.code if isinstance(stop.code, int) else (0 if stop.code is None else 2)
    text = err.getvalue()
    assert "Traceback" not in text, text
    assert "\x1b" not in text, text  # nothing echoed carries an escape sequence
    assert code in (0, 1, 2), (code, text)
    if code == 2:
        assert "error:" in error_line(text), text
    return code, out.getvalue(), text


def error_line(err: str) -> str:
    """The last non-empty line of stderr (the error message)."""
    return [ln for ln in err.split("\n") if ln.strip()][-1]
