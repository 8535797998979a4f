"""Holes of the second hardening round in the sweep and in output folders, each a probe that
failed before its fix: an edited table adopted on resume, foreign files deleted from units/, a
killed ``reproduce`` that ``--force`` could not rerun, and worker pools sized without regard to
what one worker of the experiment takes."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap

import pytest

import asrn._validate as validate
from asrn._io import WRITTEN_LIST
from hardening_support import PROBE, cli, error_line, probe_sweep, run_in_process


def _resume(out):
    return cli(["sweep", str(out.parent / "sweep.toml"), "--out", str(out), "--resume", "--no-progress"])


# -- resume and the results table -----------------------------------------------------------


def test_resume_without_the_written_list_refuses_an_edited_table_and_keeps_it(tmp_path, monkeypatch):
    run_in_process(monkeypatch)
    out = probe_sweep(tmp_path)
    table = out / "results.csv"
    edited = table.read_text().replace("ok", "ok ", 1)  # the user's edit
    table.write_text(edited)
    (out / WRITTEN_LIST).unlink()
    code, _, err = _resume(out)
    assert code == 2 and "results.csv" in error_line(err) and "digest" in error_line(err), err
    assert table.read_text() == edited  # not rewritten


def test_resume_without_the_written_list_adopts_the_table_the_manifest_vouches_for(tmp_path, monkeypatch):
    run_in_process(monkeypatch)
    out = probe_sweep(tmp_path)
    table = (out / "results.csv").read_bytes()
    (out / WRITTEN_LIST).unlink()
    code, stdout, err = _resume(out)
    assert code == 0 and "6 already finished, 0 run" in stdout, err
    assert (out / "results.csv").read_bytes() == table
    assert "results.csv" in json.loads((out / WRITTEN_LIST).read_text())["files"]


# -- temporaries in units/ ------------------------------------------------------------------


def test_resume_removes_only_the_temporaries_asrn_itself_leaves(tmp_path, monkeypatch):
    run_in_process(monkeypatch)
    out = probe_sweep(tmp_path)
    units = out / "units"
    theirs = [".notes.tmp.txt", ".c0-s0.tmp-draft", ".tmpfile", ".x.tmp123.json", ".c9-s0.tmp77.json"]
    for name in theirs:
        (units / name).write_text("mine")
    ours = [".c0-s1.tmp4242.json", ".c1-s2.json.tmp99"]  # today's and the earlier unit writer's
    for name in ours:
        (units / name).write_text("{")
    code, _, err = _resume(out)
    assert code == 0, err
    assert all((units / name).read_text() == "mine" for name in theirs)
    assert not any((units / name).exists() for name in ours)


# -- write-ahead ownership: a killed command can be rerun with --force -----------------------

KILLED_REPRODUCE = textwrap.dedent(
    """
    import os, signal, sys
    import asrn.experiments.reproduce as reproduce

    def run_figures(preset, figures, out, seed, progress=True):
        (out / "fig4").mkdir(exist_ok=True)
        (out / "fig4" / "fig4.csv").write_text("half a run")  # written, not yet recorded
        os.kill(os.getpid(), getattr(signal, sys.argv[2]))

    reproduce.run_figures = run_figures
    from asrn.cli import main
    main(["reproduce", "fig4", "--smoke", "--no-progress", "--out", sys.argv[1]])
    """
)


@pytest.mark.parametrize("sig", ["SIGKILL", "SIGTERM"])
def test_a_killed_reproduce_can_be_rerun_with_force(tmp_path, sig):
    out = tmp_path / "results"
    proc = subprocess.run([sys.executable, "-c", KILLED_REPRODUCE, str(out), sig], capture_output=True, text=True)
    assert proc.returncode == -getattr(signal, sig), proc.stderr
    assert (out / "fig4" / "fig4.csv").read_text() == "half a run"
    code, _, err = cli(["reproduce", "fig4", "--smoke", "--no-progress", "--out", str(out)])
    assert code == 2 and "exists from an earlier run; pass --force" in error_line(err), err
    code, _, err = cli(["reproduce", "fig4", "--smoke", "--no-progress", "--out", str(out), "--force"])
    assert code == 0, err
    assert (out / "fig4" / "fig4.csv").read_text() != "half a run"
    listed = json.loads((out / WRITTEN_LIST).read_text())["files"]
    assert all("sha256" in entry for entry in listed.values())  # nothing left pending after a whole run


def test_a_users_file_at_a_claimed_path_is_still_refused(tmp_path):
    out = tmp_path / "results"
    (out / "fig4").mkdir(parents=True)
    (out / "fig4" / "fig4.csv").write_text("mine")
    code, _, err = cli(["reproduce", "fig4", "--smoke", "--no-progress", "--out", str(out), "--force"])
    assert code == 2 and "was not written by asrn" in error_line(err)
    assert (out / "fig4" / "fig4.csv").read_text() == "mine"


# -- worker pools -----------------------------------------------------------------------------


def _little_memory(monkeypatch, gib):
    monkeypatch.setattr(validate, "available_memory", lambda: gib * 2**30)


def test_a_huge_workers_is_refused_not_capped_to_the_units(tmp_path, monkeypatch):
    _little_memory(monkeypatch, 16)
    (tmp_path / "sweep.toml").write_text(PROBE)  # 6 units
    code, _, err = cli(["sweep", str(tmp_path / "sweep.toml"), "--out", str(tmp_path / "o"), "--workers", "100000000"])
    assert code == 2 and "--workers 100000000" in error_line(err), err
    assert not (tmp_path / "o").exists()


@pytest.mark.deep
def test_a_deep_experiments_workers_are_counted_at_what_a_torch_process_takes(tmp_path, monkeypatch):
    pytest.importorskip("torch")
    _little_memory(monkeypatch, 3)
    spec = tmp_path / "sweep.toml"
    spec.write_text('experiment = "consultant"\nseeds = { start = 0, count = 8 }\n[params]\nsmoke = true\n')
    code, _, err = cli(["sweep", str(spec), "--out", str(tmp_path / "o"), "--workers", "8", "--dry-run"])
    assert code == 2 and "a pool of 8 worker processes" in error_line(err), err
    # the same pool for the probe experiment (no torch) fits
    (tmp_path / "probe.toml").write_text(PROBE.replace("seeds = [0, 1, 2]", "seeds = [0, 1, 2, 3]"))
    probe = ["sweep", str(tmp_path / "probe.toml"), "--out", str(tmp_path / "p"), "--workers", "8", "--dry-run"]
    code, _, err = cli(probe)
    assert code == 0, err
