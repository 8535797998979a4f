"""Data loss: asrn never overwrites or deletes a file it did not write, and a fault mid-write
(a full disk) leaves every finished result in place and nothing half-written.

The rules (the guide's guarantees page): a command writes only inside ``--out``; a file there that asrn did not
write, or that changed since, is refused by name even with ``--force``; ``--force`` replaces what
an earlier asrn run wrote; an empty ``--out`` is an error.
"""

from __future__ import annotations

import errno
import json
import os
import subprocess

import pytest

import asrn._io.atomic as aio  # the writers look atomic_write up here: a patch of it reaches them all
from asrn._io import WRITTEN_LIST, DirLock, OutputDir, UsageError, atomic_write, write_text_atomic
from asrn.sweep import store
from hardening_support import PROBE, cli, error_line, probe_sweep, run_in_process

# --------------------------------------------------------------------------------------------
# OutputDir: the one mechanism every writing command uses
# --------------------------------------------------------------------------------------------


def test_output_dir_writes_records_and_replaces_only_with_force(tmp_path):
    out = OutputDir(tmp_path / "out")
    out.write_text("a/b.txt", "one")
    out.write_text("a/b.txt", "two")  # a file this run wrote may be rewritten
    listed = json.loads((tmp_path / "out" / WRITTEN_LIST).read_text())["files"]
    assert list(listed) == ["a/b.txt"] and listed["a/b.txt"]["size"] == 3
    with pytest.raises(UsageError, match="exists from an earlier run; pass --force"):
        OutputDir(tmp_path / "out").write_text("a/b.txt", "three")
    OutputDir(tmp_path / "out", force=True).write_text("a/b.txt", "three")
    assert (tmp_path / "out" / "a" / "b.txt").read_text() == "three"


@pytest.mark.parametrize("force", [False, True])
def test_output_dir_never_touches_a_file_it_did_not_write(tmp_path, force):
    root = tmp_path / "out"
    OutputDir(root).write_text("report.md", "asrn's")
    (root / "mine.md").write_text("the user's")
    (root / "report.md").write_text("edited by the user")
    out = OutputDir(root, force=force)
    with pytest.raises(UsageError, match="mine.md' exists and was not written by asrn"):
        out.write_text("mine.md", "x")
    with pytest.raises(UsageError, match="report.md' was changed since asrn wrote it"):
        out.write_text("report.md", "x")
    with pytest.raises(UsageError, match="mine.md' was not written by asrn; refusing to delete it"):
        out.remove("mine.md")
    assert (root / "mine.md").read_text() == "the user's"
    assert (root / "report.md").read_text() == "edited by the user"


@pytest.mark.parametrize(
    ("setup", "name", "match"),
    [
        (lambda r: (r / "fig2").write_text("x"), "fig2/fig2.png", "fig2' is in the way: a folder is due there"),
        (lambda r: (r / "fig2").symlink_to(r.parent), "fig2/fig2.png", "fig2' is a symbolic link"),
        (lambda r: (r / "fig2.png").mkdir(), "fig2.png", "fig2.png' is in the way"),
        (lambda r: (r / "x.png").symlink_to(r.parent / "elsewhere"), "x.png", "x.png' is in the way"),
        (lambda r: None, "../escape.txt", "is not a file name inside --out"),
        (lambda r: None, "/etc/passwd", "is not a file name inside --out"),
        (lambda r: None, WRITTEN_LIST, "is not a file name inside --out"),
    ],
)
def test_output_dir_refuses_links_plain_files_and_paths_outside(tmp_path, setup, name, match):
    root = tmp_path / "out"
    root.mkdir()
    setup(root)
    with pytest.raises(UsageError, match=match):
        OutputDir(root, force=True).claim(name)
    assert not (tmp_path / "escape.txt").exists()


def test_output_dir_refuses_empty_file_unwritable_and_a_bad_list(tmp_path, monkeypatch):
    for bad in ("", "  ", None):
        with pytest.raises(UsageError, match="empty path"):
            OutputDir(bad)
    (tmp_path / "plain").write_text("x")
    with pytest.raises(UsageError, match="exists and is not a folder"):
        OutputDir(tmp_path / "plain")
    (tmp_path / "link").symlink_to(tmp_path / "nowhere")
    with pytest.raises(UsageError, match="broken symbolic link"):
        OutputDir(tmp_path / "link")
    (tmp_path / "real").mkdir()
    (tmp_path / "alias").symlink_to(tmp_path / "real")
    OutputDir(tmp_path / "alias")  # a folder the user named may be a link ...
    with pytest.raises(UsageError, match="is a symbolic link"):
        OutputDir(tmp_path / "alias", link_ok=False)  # ... one asrn chose may not
    (tmp_path / "real" / WRITTEN_LIST).write_text("[1]")
    with pytest.raises(UsageError, match="is not a list of files asrn wrote"):
        OutputDir(tmp_path / "real")
    monkeypatch.setattr(os, "access", lambda *a, **k: False)
    with pytest.raises(UsageError, match="is not writable"):
        OutputDir(tmp_path / "ro")


# --------------------------------------------------------------------------------------------
# Faults mid-write
# --------------------------------------------------------------------------------------------


def _enospc(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def test_atomic_write_on_a_full_disk_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "table.csv"
    path.write_text("old")
    monkeypatch.setattr(os, "fsync", _enospc)
    with pytest.raises(OSError, match="No space"):
        write_text_atomic(path, "new")
    with pytest.raises(OSError), atomic_write(path) as fh:
        fh.write("half")
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.csv"]


def test_disk_full_mid_sweep_keeps_finished_units_and_resumes_to_the_same_table(tmp_path, monkeypatch):
    run_in_process(monkeypatch)
    table = (probe_sweep(tmp_path, name="whole") / "results.csv").read_bytes()
    spec = tmp_path / "whole.toml"
    real = store.write_unit
    written = []

    def fill_up(path, record):
        if len(written) == 3:
            _enospc()
        real(path, record)
        written.append(path)

    monkeypatch.setattr(store, "write_unit", fill_up)
    out = tmp_path / "cut"
    code, _, err = cli(["sweep", str(spec), "--out", str(out), "--no-progress"])
    assert code == 1 and "the disk is full; the units finished so far are kept" in error_line(err)
    assert sorted(p.name for p in (out / "units").iterdir()) == sorted(p.name for p in written)
    assert not (out / "results.csv").exists()
    monkeypatch.setattr(store, "write_unit", real)
    code, stdout, err = cli(["sweep", str(spec), "--out", str(out), "--resume", "--no-progress"])
    assert code == 0 and "3 already finished, 3 run" in stdout
    assert (out / "results.csv").read_bytes() == table


def test_disk_full_writing_the_table_or_the_report_is_one_line_and_resumable(tmp_path, monkeypatch):
    run_in_process(monkeypatch)
    out = probe_sweep(tmp_path)
    table = (out / "results.csv").read_bytes()
    real = aio.atomic_write

    def full_for(suffix):
        def write(path, mode="w"):
            if str(path).endswith(suffix):
                _enospc()
            return real(path, mode)

        return write

    monkeypatch.setattr(aio, "atomic_write", full_for("report.html"))
    code, _, err = cli(["report", str(out)])
    assert code == 1 and "no space left on the device" in error_line(err)
    assert not (out / "report" / "report.html").exists()
    (out / "results.csv").rename(tmp_path / "moved.csv")
    monkeypatch.setattr(aio, "atomic_write", full_for("results.csv"))
    spec = str(tmp_path / "sweep.toml")
    code, _, err = cli(["sweep", spec, "--out", str(out), "--resume", "--no-progress"])
    assert code == 1 and "the disk is full" in error_line(err)
    monkeypatch.setattr(aio, "atomic_write", real)
    assert cli(["sweep", spec, "--out", str(out), "--resume", "--no-progress"])[0] == 0
    assert (out / "results.csv").read_bytes() == table
    assert cli(["report", str(out), "--force"])[0] == 0


def _mount_tmpfs(path, options):
    path.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "asrn-test", str(path)], capture_output=True)
    if done.returncode != 0:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    return path


def test_a_real_full_disk_and_a_read_only_folder(tmp_path, monkeypatch):
    run_in_process(monkeypatch)
    out = probe_sweep(tmp_path)
    tiny = _mount_tmpfs(tmp_path / "tiny", "size=64k")
    ro = _mount_tmpfs(tmp_path / "ro", "ro,size=64k")
    try:
        code, _, err = cli(["report", str(out), "--out", str(tiny / "report")])
        assert code == 1 and "no space left on the device" in error_line(err)
        left = [p.name for p in (tiny / "report").iterdir()]
        assert not [n for n in left if ".tmp" in n], left  # no half-written temporaries
        code, _, err = cli(["report", str(out), "--out", str(ro / "report")])
        assert code == 2 and "error" in error_line(err)
        code, _, err = cli(["sweep", str(tmp_path / "sweep.toml"), "--out", str(ro / "s"), "--no-progress"])
        assert code == 2 and "error" in error_line(err)
    finally:
        subprocess.run(["umount", str(tiny)], check=False)
        subprocess.run(["umount", str(ro)], check=False)


# --------------------------------------------------------------------------------------------
# The commands
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["report.md", "report.html", "summary.csv", "mean.png"])
def test_report_refuses_to_overwrite_a_users_file_even_with_force(tmp_path, monkeypatch, name):
    run_in_process(monkeypatch)
    out = probe_sweep(tmp_path)
    (out / "report").mkdir()
    (out / "report" / name).write_text("the user's own")
    for extra in ([], ["--force"]):
        code, _, err = cli(["report", str(out), *extra])
        assert code == 2 and f"{name}' exists and was not written by asrn" in error_line(err)
    assert (out / "report" / name).read_text() == "the user's own"
    assert sorted(p.name for p in (out / "report").iterdir()) == [name]  # nothing else written first


def test_report_replaces_its_own_files_only_with_force(tmp_path, monkeypatch):
    run_in_process(monkeypatch)
    out = probe_sweep(tmp_path)
    assert cli(["report", str(out)])[0] == 0
    code, _, err = cli(["report", str(out)])
    assert code == 2 and "exists from an earlier run; pass --force" in error_line(err)
    assert cli(["report", str(out), "--force"])[0] == 0
    for bad in (["--out", ""], ["--out", str(out / "results.csv")]):
        code, _, err = cli(["report", str(out), *bad])
        assert code == 2, err
    (out / "report").rename(tmp_path / "old-report")
    (out / "report").symlink_to(tmp_path / "old-report")
    code, _, err = cli(["report", str(out), "--force"])
    assert code == 2 and "is a symbolic link" in error_line(err)


def test_sweep_refuses_an_empty_out_a_plain_file_a_foreign_folder_and_a_linked_units_folder(tmp_path, monkeypatch):
    run_in_process(monkeypatch)
    spec = tmp_path / "s.toml"
    spec.write_text(PROBE)
    (tmp_path / "plain").write_text("x")
    (tmp_path / "theirs").mkdir()
    (tmp_path / "theirs" / "notes.txt").write_text("keep")
    for out, match in [("", "empty path"), (tmp_path / "plain", "not a directory"), (tmp_path / "theirs", "holds no")]:
        code, _, err = cli(["sweep", str(spec), "--out", str(out), "--no-progress"])
        assert code == 2 and match in error_line(err), err
    assert (tmp_path / "theirs" / "notes.txt").read_text() == "keep"
    out = probe_sweep(tmp_path, name="s")
    (out / "units").rename(tmp_path / "units-elsewhere")
    (out / "units").symlink_to(tmp_path / "units-elsewhere")
    code, _, err = cli(["sweep", str(spec), "--out", str(out), "--resume", "--no-progress"])
    assert code == 2 and "units' is a symbolic link" in error_line(err)


def test_a_sweep_directory_from_before_the_written_list_resumes(tmp_path, monkeypatch):
    run_in_process(monkeypatch)
    out = probe_sweep(tmp_path)
    table = (out / "results.csv").read_bytes()
    (out / WRITTEN_LIST).unlink()
    code, stdout, err = cli(["sweep", str(tmp_path / "sweep.toml"), "--out", str(out), "--resume", "--no-progress"])
    assert code == 0 and "6 already finished, 0 run" in stdout, err
    assert (out / "results.csv").read_bytes() == table
    assert "results.csv" in json.loads((out / WRITTEN_LIST).read_text())["files"]


@pytest.mark.parametrize(
    ("argv", "name"),
    [
        (["reproduce", "fig2", "--smoke"], "report.md"),
        (["reproduce", "fig2", "--smoke", "--force"], "fig2/fig2.csv"),
        (["study", "all", "--smoke", "--force"], "report.html"),
        pytest.param(["consultant", "--smoke", "--force"], "summary.json", marks=pytest.mark.deep),
        (["report", "SWEEP", "--force"], "summary.csv"),
    ],
)
def test_every_writing_command_refuses_a_users_file_before_running(tmp_path, monkeypatch, argv, name):
    if argv[0] == "consultant":
        pytest.importorskip("stable_baselines3")
    run_in_process(monkeypatch)
    out = tmp_path / "out"
    (out / name).parent.mkdir(parents=True)
    (out / name).write_text("the user's own")
    if argv[1] == "SWEEP":
        argv = [argv[0], str(probe_sweep(tmp_path)), *argv[2:]]
    code, _, err = cli([*argv, "--out", str(out)])
    assert code == 2 and f"{name}' exists and was not written by asrn" in error_line(err), err
    assert (out / name).read_text() == "the user's own"
    assert not [p for p in out.rglob("*") if p.is_file() and p.relative_to(out).as_posix() != name]  # wrote nothing


def test_disk_full_during_reproduce_is_one_line_leaves_no_half_file_and_reruns(tmp_path, monkeypatch):
    real = aio.atomic_write

    def full(path, mode="w"):
        if str(path).endswith(".png"):
            _enospc()
        return real(path, mode)

    out = tmp_path / "out"
    monkeypatch.setattr(aio, "atomic_write", full)
    code, _, err = cli(["reproduce", "fig2", "--smoke", "--no-progress", "--out", str(out)])
    assert code == 1 and "no space left on the device" in error_line(err)
    files = [p for p in out.rglob("*") if p.is_file()]
    assert not [p for p in files if ".tmp" in p.name]  # nothing half-written
    monkeypatch.setattr(aio, "atomic_write", real)
    code, _, err = cli(["reproduce", "fig2", "--smoke", "--no-progress", "--force", "--out", str(out)])
    assert code == 0, err  # what the failed run wrote is asrn's to replace
    assert (out / "fig2" / "fig2.png").stat().st_size > 0


def test_two_runs_writing_into_one_folder_at_once_keep_each_others_entries(tmp_path):
    # e.g. two `asrn drive` variants started side by side with the same --out
    first, second = OutputDir(tmp_path / "out"), OutputDir(tmp_path / "out")
    first.write_text("runs/a.json", "a")
    second.write_text("runs/b.json", "b")  # second's view predates a.json
    first.write_text("runs/a2.json", "a2")
    listed = json.loads((tmp_path / "out" / WRITTEN_LIST).read_text())["files"]
    assert sorted(listed) == ["runs/a.json", "runs/a2.json", "runs/b.json"]
    again = OutputDir(tmp_path / "out", force=True)
    again.write_text("runs/b.json", "b again")  # an earlier run's file, replaceable with force
    second.remove("runs/b.json")
    assert "runs/b.json" not in json.loads((tmp_path / "out" / WRITTEN_LIST).read_text())["files"]


def test_a_sweep_leaves_no_lock_file_and_two_drivers_cannot_share_a_folder(tmp_path, monkeypatch):
    run_in_process(monkeypatch)
    out = probe_sweep(tmp_path)
    assert sorted(p.name for p in out.iterdir()) == [WRITTEN_LIST, "manifest.json", "results.csv", "units"]
    held = DirLock(out, command="asrn sweep probe").acquire()
    try:
        code, _, err = cli(["sweep", str(tmp_path / "sweep.toml"), "--out", str(out), "--resume", "--no-progress"])
        assert code == 2 and "is in use by asrn sweep probe" in error_line(err)
    finally:
        held.release()
    assert cli(["sweep", str(tmp_path / "sweep.toml"), "--out", str(out), "--resume", "--no-progress"])[0] == 0
