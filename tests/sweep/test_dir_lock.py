"""asrn._io.DirLock: one command at a time per folder, for every command that writes one."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap

import pytest

from asrn._io import LOCK_NAME, DirBusyError, DirLock, UsageError, locked_dir

HOLD = textwrap.dedent(
    """
    import sys, time
    from asrn._io import DirLock
    DirLock(sys.argv[1], command="asrn probe-holder").acquire()
    print("held", flush=True)
    time.sleep(60)
    """
)


def _holder(folder):
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(folder)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_a_second_process_is_refused_naming_the_holder_and_the_lock_dies_with_it(tmp_path):
    proc = _holder(tmp_path)
    try:
        with pytest.raises(DirBusyError, match=rf"is in use by asrn probe-holder \(process {proc.pid} on .*since "):
            DirLock(tmp_path, command="asrn sweep").acquire()
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert (tmp_path / LOCK_NAME).is_file()  # a killed holder leaves its lock file ...
    with locked_dir(tmp_path, command="asrn reproduce") as lock:  # ... which the next command takes over
        assert lock.held
        holder = json.loads((tmp_path / LOCK_NAME).read_text())
        assert (holder["pid"], holder["command"]) == (os.getpid(), "asrn reproduce")
    assert not (tmp_path / LOCK_NAME).exists()  # released: no lock file left behind


def test_a_second_lock_in_the_same_process_is_refused_too(tmp_path):
    with DirLock(tmp_path, command="asrn sweep outer"):
        with pytest.raises(DirBusyError, match=rf"asrn sweep outer \(process {os.getpid()} "):
            DirLock(tmp_path, command="inner").acquire()
        assert (tmp_path / LOCK_NAME).exists()  # still held by the first one
    assert not (tmp_path / LOCK_NAME).exists()


def test_a_file_of_the_users_by_the_lock_name_is_refused_not_overwritten(tmp_path):
    (tmp_path / LOCK_NAME).write_text("my notes\n")
    with pytest.raises(UsageError, match="is in the way"):
        DirLock(tmp_path).acquire()
    assert (tmp_path / LOCK_NAME).read_text() == "my notes\n"
    (tmp_path / LOCK_NAME).unlink()
    os.symlink(tmp_path / "elsewhere", tmp_path / LOCK_NAME)
    with pytest.raises(UsageError, match="symbolic link"):
        DirLock(tmp_path).acquire()
    assert not (tmp_path / "elsewhere").exists()


def test_bad_places_are_usage_errors(tmp_path):
    with pytest.raises(UsageError, match="cannot lock the folder"):
        DirLock(tmp_path / "missing").acquire()
    (tmp_path / "file").write_text("x")
    with pytest.raises(UsageError, match="not a folder"):
        DirLock(tmp_path / "file").acquire()


def test_reproduce_holds_the_folders_lock(tmp_path):
    from hardening_support import cli, error_line

    out = tmp_path / "results"
    out.mkdir()
    proc = _holder(out)
    try:
        code, _, err = cli(["reproduce", "fig4", "--out", str(out), "--smoke", "--no-progress"])
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert code == 2 and f"is in use by asrn probe-holder (process {proc.pid}" in error_line(err)
    assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]  # nothing written
    code, _, err = cli(["reproduce", "fig4", "--out", str(out), "--smoke", "--no-progress"])
    assert code == 0, err
    assert not (out / LOCK_NAME).exists()


def test_study_holds_the_folders_lock(tmp_path):
    from hardening_support import cli, error_line

    out = tmp_path / "studies"
    out.mkdir()
    proc = _holder(out)
    try:
        code, _, err = cli(["study", "changing", "--out", str(out), "--smoke"])
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert code == 2 and f"is in use by asrn probe-holder (process {proc.pid}" in error_line(err)
    assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]  # nothing written
    code, _, err = cli(["study", "changing", "--out", str(out), "--smoke"])
    assert code == 0, err
    assert not (out / LOCK_NAME).exists()
