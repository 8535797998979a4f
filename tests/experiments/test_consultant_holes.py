"""The consultant's messages name only options it has."""

from __future__ import annotations

import pytest


def test_too_many_seeds_is_refused_naming_the_consultants_own_options(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from asrn.cli import main
    from asrn.sweep.spec import MAX_UNITS

    argv = ["consultant", "--smoke", "--no-progress", "--variant", "none", "asrn", "--out", str(tmp_path / "c")]
    assert main([*argv, "--seeds", str(MAX_UNITS // 2 + 1)]) == 2
    err = capsys.readouterr().err
    assert "--max-units" not in err and "--seeds" in err and "--seed-start" in err and err.count("\n") == 1
    assert not (tmp_path / "c" / "sweep").exists()  # refused before any sweep is made


def test_a_second_command_in_the_same_folder_is_refused_at_once(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from asrn._io import DirLock
    from asrn.cli import main

    (tmp_path / "c").mkdir()
    with DirLock(tmp_path / "c", command="asrn consultant"):
        argv = ["consultant", "--smoke", "--no-progress", "--variant", "none", "--out", str(tmp_path / "c")]
        assert main(argv) == 2
    assert "is in use by asrn consultant" in capsys.readouterr().err
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == []  # nothing written, the lock removed
