"""Sweeps: spec validation, resume after SIGKILL, failures, identical tables across backends."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from asrn.cli import main
from asrn.experiments.registry import BanditParams, run_bandit
from asrn.sweep import SweepDirError, load_spec, parse_spec, read_results, run_sweep

BANDIT = """
experiment = "bandit"
name = "small"
seeds = {{ start = 0, count = {seeds} }}
[params]
agents = 20
pulls = {pulls}
sigma_left = 0.0
engine = "numpy"
[grid]
sigma_right = [2.0, 10.0]
asrn = [false, true]
"""

PROBE = """
experiment = "probe"
seeds = [0, 1, 2]
[params]
fail_seed = 1
[grid]
loc = [0, 5]
"""


def _write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _spec(seeds: int = 3, pulls: int = 500) -> dict:
    import tomllib

    return tomllib.loads(BANDIT.format(seeds=seeds, pulls=pulls))


# --------------------------------------------------------------------------------------------
# Specs refused before anything runs
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda d: d.update(experiment="nope"), "experiment: unknown experiment 'nope'"),
        (lambda d: d["params"].update(bogus=1), "params.bogus: unknown parameter"),
        (lambda d: d["grid"].update(bogus=[1]), "grid.bogus: unknown parameter"),
        (lambda d: d["params"].update(agents=2.5), "params.agents: must be of type int"),
        (lambda d: d["params"].update(agents=True), "params.agents: must be of type int"),
        (lambda d: d["params"].update(asrn="yes"), "params.asrn: must be of type bool"),
        (lambda d: d["grid"].update(alpha=["0.1"]), "grid.alpha: must be of type float"),
        (lambda d: d["grid"].update(alpha=[]), "grid.alpha: empty grid"),
        (lambda d: d["grid"].update(alpha=0.1), "grid.alpha: must be a list"),
        (lambda d: d["grid"].update(n_bins=[4, 4]), "grid.n_bins: duplicate"),
        (lambda d: d["grid"].update(sigma_left=[1.0]), "grid.sigma_left: parameter is also fixed"),
        (lambda d: d.update(sweeps=3), "sweeps: unknown spec field"),
        (lambda d: d.pop("seeds"), "seeds: missing"),
        (lambda d: d.update(seeds=[0, 0]), "seeds: duplicate"),
        (lambda d: d.update(seeds=[-1]), "seeds: every seed"),
        (lambda d: d.update(seeding="random"), "seeding: must be one of"),
        (lambda d: d["grid"].update(alpha=[0.1, 1.5]), "alpha=1.5.*alpha must be a real number in"),
        (lambda d: d["params"].update(pulls=50, n_bins=10), "calibration must be >= n_bins"),
    ],
)
def test_malformed_spec_names_the_field(edit, field):
    data = _spec()
    edit(data)
    with pytest.raises(ValueError, match=field):
        parse_spec(data)


def test_malformed_spec_refused_by_cli_before_anything_runs(tmp_path, capsys):
    spec = _write(tmp_path, BANDIT.format(seeds=2, pulls=500).replace("asrn = [false, true]", "asrn = []"))
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    assert "grid.asrn: empty grid" in capsys.readouterr().err
    assert not out.exists()
    bad_toml = _write(tmp_path, "experiment = ", "bad.toml")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_spec(bad_toml)


@pytest.mark.parametrize("path", sorted((Path(__file__).parents[2] / "examples" / "sweeps").glob("*.toml")))
def test_example_specs_are_valid(path):
    spec = load_spec(path)
    assert spec.units() and spec.name == path.stem


def test_linspace_grid_and_units():
    data = _spec(seeds=2)
    data["grid"] = {"sigma_right": {"start": 0.0, "stop": 1.0, "num": 6}, "n_bins": [5, 7]}
    spec = parse_spec(data)
    assert spec.grid["sigma_right"] == [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
    units = spec.units()
    assert len(units) == 6 * 2 * 2 and spec.n_cells == 12
    # canonical order: first grid key slowest, then the second, seeds innermost
    assert [(u.params["sigma_right"], u.params["n_bins"], u.seed) for u in units[:5]] == [
        (0.0, 5, 0),
        (0.0, 5, 1),
        (0.0, 7, 0),
        (0.0, 7, 1),
        (0.2, 5, 0),
    ]


@pytest.mark.parametrize("engine", ["numpy", "fast"])
def test_unit_is_reproducible_outside_the_sweep(tmp_path, engine):
    data = _spec(seeds=2)
    data["params"]["engine"] = engine
    run_sweep(data, tmp_path / "s", workers=1, progress=False)
    rows, types = read_results(tmp_path / "s")
    assert types["n_right"] == "int" and types["asrn"] == "bool" and types["fraction_right"] == "float"
    row = rows[3]  # cell 1 (sigma_right 2, asrn on), seed 1
    direct = run_bandit(BanditParams(agents=20, pulls=500, sigma_right=2.0, asrn=True, engine=engine), 1)
    assert (row["sigma_right"], row["asrn"], row["seed"]) == (2.0, True, 1)
    assert {k: row[k] for k in direct} == direct


def test_independent_seeding_gives_cells_their_own_streams(tmp_path):
    common = parse_spec({"experiment": "probe", "seeds": [0], "grid": {"label": ["a", "b"]}})
    indep = parse_spec({**common.to_dict(), "seeding": "independent"})
    run_sweep(common, tmp_path / "c", workers=1, progress=False)
    run_sweep(indep, tmp_path / "i", workers=1, progress=False)
    c, _ = read_results(tmp_path / "c")
    i, _ = read_results(tmp_path / "i")
    assert c[0]["mean"] == c[1]["mean"]
    assert i[0]["mean"] != i[1]["mean"]
    assert i[0]["mean"] != c[0]["mean"]


# --------------------------------------------------------------------------------------------
# Failures
# --------------------------------------------------------------------------------------------


def test_failing_unit_recorded_others_go_on(tmp_path, capsys):
    spec = _write(tmp_path, PROBE)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "2", "--no-progress"]) == 1
    assert "2 failed" in capsys.readouterr().out
    rows, _ = read_results(out)
    assert [r["status"] for r in rows] == ["ok", "failed", "ok"] * 2
    failed = [r for r in rows if r["status"] == "failed"]
    assert all(r["error"] == "RuntimeError: probe asked to fail on seed 1" and r["mean"] is None for r in failed)
    assert all(isinstance(r["mean"], float) and r["error"] is None for r in rows if r["status"] == "ok")
    record = json.loads((out / "units" / "c0-s1.json").read_text())
    assert "Traceback" in record["traceback"] and record["status"] == "failed"
    # resume retries the failed units only (still failing), and keeps the rest
    ok_file = out / "units" / "c0-s0.json"
    before = ok_file.stat().st_mtime_ns
    summary = run_sweep(load_spec(spec), out, workers=1, resume=True, progress=False)
    assert (summary.reused, summary.ran, summary.failed) == (4, 2, 2)
    assert ok_file.stat().st_mtime_ns == before


def test_crashed_worker_fails_only_its_unit(tmp_path):
    spec = {"experiment": "probe", "seeds": [0, 1, 2, 3], "params": {"crash_seed": 1, "sleep": 0.02}}
    summary = run_sweep(spec, tmp_path / "out", workers=2, progress=False)
    rows, _ = read_results(tmp_path / "out")
    assert [r["status"] for r in rows] == ["ok", "failed", "ok", "ok"]
    assert rows[1]["error"].startswith("worker process died while running this unit")
    assert summary.failed == 1


# --------------------------------------------------------------------------------------------
# The directory: refusals and resume
# --------------------------------------------------------------------------------------------


def test_existing_dir_and_changed_spec_refused(tmp_path):
    out = tmp_path / "out"
    run_sweep(_spec(seeds=1), out, workers=1, progress=False)
    with pytest.raises(SweepDirError, match="already holds a sweep; pass --resume"):
        run_sweep(_spec(seeds=1), out, workers=1, progress=False)
    changed = _spec(seeds=2, pulls=600)
    with pytest.raises(SweepDirError, match=r"changed: params.pulls: 500 -> 600; seeds: added \[1\]"):
        run_sweep(changed, out, workers=1, resume=True, progress=False)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "x.txt").write_text("x")
    with pytest.raises(SweepDirError, match="holds no sweep"):
        run_sweep(_spec(seeds=1), tmp_path / "other", workers=1, progress=False)
    summary = run_sweep(_spec(seeds=1), out, workers=1, resume=True, progress=False)
    assert (summary.reused, summary.ran) == (4, 0)
    # two drivers on one directory: the second is refused while the first holds it
    from asrn._io import DirLock

    held = DirLock(out, command="asrn sweep probe").acquire()
    try:
        with pytest.raises(SweepDirError, match=r"is in use by asrn sweep probe"):
            run_sweep(_spec(seeds=1), out, workers=1, resume=True, progress=False)
    finally:
        held.release()


def test_sigkill_mid_sweep_then_resume_gives_the_uninterrupted_table(tmp_path):
    spec = _write(tmp_path, BANDIT.format(seeds=6, pulls=1500))  # 24 units of ~40 ms
    reference = tmp_path / "reference"
    run_sweep(load_spec(spec), reference, workers=2, progress=False)

    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "asrn.cli", "sweep", str(spec), "--out", str(out), "--workers", "2", "--no-progress"]
    # Its own session, so that the SIGKILL reaches the pool's workers too, as a killed job's would.
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while len(list((out / "units").glob("c*.json"))) < 4:
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, "no units finished"
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    proc.stderr.close()
    done = len(list((out / "units").glob("c*.json")))
    assert 4 <= done < 24
    assert not (out / "results.csv").exists()
    # A unit file half-written when the kill came: never renamed into place, so discarded.
    (out / "units" / ".c0-s5.json.tmp4242").write_text('{"uid": "c0-s1')

    summary = run_sweep(load_spec(spec), out, workers=2, resume=True, progress=False)
    assert (summary.reused, summary.ran, summary.failed) == (done, 24 - done, 0)
    assert not list((out / "units").glob(".*tmp*"))
    assert (out / "results.csv").read_bytes() == (reference / "results.csv").read_bytes()


# --------------------------------------------------------------------------------------------
# Backends
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def ray_session():
    ray = pytest.importorskip("ray")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def local_tables(tmp_path_factory):
    base = tmp_path_factory.mktemp("backends")
    tables = {}
    for workers in (1, 2):
        run_sweep(_spec(seeds=4), base / f"w{workers}", workers=workers, progress=False)
        tables[workers] = (base / f"w{workers}" / "results.csv").read_bytes()
    return tables


def test_local_pool_1_and_2_workers_identical(local_tables):
    assert local_tables[1] == local_tables[2]
    assert local_tables[1].count(b"\n") == 1 + 16


@pytest.mark.ray
def test_ray_backend_identical_to_local(ray_session, local_tables, tmp_path):
    summary = run_sweep(_spec(seeds=4), tmp_path / "ray", backend="ray", progress=False)
    assert summary.ok and summary.ran == 16
    assert (tmp_path / "ray" / "results.csv").read_bytes() == local_tables[1]
    assert ray_session.is_initialized()  # a session the caller owns is left running


@pytest.mark.ray
def test_ray_backend_joins_a_cluster_by_address(ray_session, local_tables, tmp_path):
    # This test session's Ray instance is the cluster; a separate `asrn sweep` process joins it.
    address = ray_session.get_runtime_context().gcs_address
    spec = _write(tmp_path, BANDIT.format(seeds=4, pulls=500))
    cmd = [sys.executable, "-m", "asrn.cli", "sweep", str(spec), "--out", str(tmp_path / "joined")]
    res = subprocess.run(
        [*cmd, "--backend", "ray", "--address", address, "--no-progress"], capture_output=True, text=True, timeout=300
    )
    assert res.returncode == 0, res.stderr
    assert "Connected to Ray cluster" in res.stderr or "existing Ray cluster" in res.stderr
    assert (tmp_path / "joined" / "results.csv").read_bytes() == local_tables[1]


def test_table_values_are_exact(tmp_path):
    # floats are written with repr, so they read back bit for bit
    run_sweep(_spec(seeds=1), tmp_path / "s", workers=1, progress=False)
    rows, _ = read_results(tmp_path / "s")
    record = json.loads((tmp_path / "s" / "units" / "c3-s0.json").read_text())
    assert rows[3]["q_right_mean"] == record["result"]["q_right_mean"]
    assert np.isfinite(rows[3]["q_right_mean"])


@pytest.mark.deep
def test_deep_experiments_are_registered_and_validated():
    for name in ("consultant", "drive"):
        spec = parse_spec({"experiment": name, "seeds": [0], "grid": {"variant": ["none", "uniform", "asrn"]}})
        assert spec.n_cells == 3
        with pytest.raises(ValueError, match="variant must be one of"):
            parse_spec({"experiment": name, "seeds": [0], "params": {"variant": "bogus"}})
    with pytest.raises(ValueError, match="net_width"):
        parse_spec({"experiment": "drive", "seeds": [0], "params": {"net_width": 0}})
    with pytest.raises(ValueError, match="params.steps: must be of type int"):
        parse_spec({"experiment": "consultant", "seeds": [0], "params": {"steps": "many"}})
