"""Without the ray extra, ``--backend ray`` is refused in one line naming the install, before the
sweep directory is made (a dry run included)."""

from __future__ import annotations

import sys

import pytest

from asrn.cli import main
from asrn.sweep.runner import check_run_options

MESSAGE = "asrn sweep: error: --backend ray needs Ray: pip install 'asrn[ray]'"


@pytest.fixture
def spec(tmp_path):
    path = tmp_path / "probe.toml"
    path.write_text('experiment = "probe"\nname = "p"\nseeds = { start = 0, count = 2 }\n[grid]\nscale = [1.0]\n')
    return path


@pytest.mark.parametrize("dry_run", [False, True])
def test_backend_ray_without_ray_is_one_line_and_creates_nothing(spec, tmp_path, monkeypatch, capsys, dry_run):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if the extra were not installed
    out = tmp_path / "sweep"
    argv = ["sweep", str(spec), "--out", str(out), "--backend", "ray", "--no-progress"]
    assert main(argv + (["--dry-run"] if dry_run else [])) == 2
    captured = capsys.readouterr()
    assert captured.err.strip().splitlines() == [MESSAGE] and captured.out == ""
    assert not out.exists()


def test_the_local_backend_does_not_need_ray(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    check_run_options(1, "local", None)
    with pytest.raises(ValueError, match=r"pip install 'asrn\[ray\]'"):
        check_run_options(1, "ray", None)
