"""The sweep package's layout: small modules by responsibility, a spec that carries its
experiment, and the names that moved out of asrn.sweep.runner still importable from it."""

from __future__ import annotations

import importlib
import warnings
from pathlib import Path

import pytest

import asrn.sweep
from asrn.sweep import backends, runner, spec, store, table
from hardening_support import PROBE, run_in_process

MOVED = {
    "MANIFEST_FORMAT": store,
    "MANIFEST_VERSION": store,
    "MAX_UNIT_BYTES": store,
    "check_out_dir": store,
    "read_manifest": store,
    "MAX_TABLE_BYTES": table,
    "read_results": table,
    "BACKENDS": backends,
    "RAY_CONNECT_TIMEOUT": backends,
    "WORKER_BYTES": backends,
    "check_address": backends,
    "check_pool": backends,
    "default_workers": backends,
    "execute_unit": backends,
}


def test_no_sweep_module_is_over_about_400_lines():
    folder = Path(asrn.sweep.__file__).parent
    sizes = {p.name: len(p.read_text().splitlines()) for p in folder.glob("*.py")}
    assert all(n <= 430 for n in sizes.values()), sizes


def test_moved_names_import_from_the_runner_warning_once(monkeypatch):
    monkeypatch.setattr(runner, "_warned", set())
    for name, home in MOVED.items():
        with pytest.warns(DeprecationWarning, match=rf"asrn.sweep.runner.{name} moved to {home.__name__}.{name}"):
            assert getattr(runner, name) is getattr(home, name)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            getattr(runner, name)  # once only
    with pytest.raises(AttributeError):
        runner.no_such_name  # noqa: B018
    # the names the runner still has, and the package's, import without a warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        from asrn.sweep.runner import SweepDirError, SweepSummary, SweepWriteError, run_sweep, summary_line  # noqa: F401

        importlib.reload(asrn.sweep)
        assert asrn.sweep.read_results is table.read_results and asrn.sweep.SweepDirError is SweepDirError


def test_a_sweep_looks_its_experiment_up_once(tmp_path, monkeypatch):
    run_in_process(monkeypatch)  # units in this process: execute_unit (the worker side) looks up by name
    calls = []
    real = spec.get_experiment
    monkeypatch.setattr(spec, "get_experiment", lambda name: calls.append(name) or real(name))
    (tmp_path / "sweep.toml").write_text(PROBE)
    parsed = spec.load_spec(tmp_path / "sweep.toml")
    assert calls == ["probe"] and parsed.exp is real("probe")
    runner.run_sweep(parsed, tmp_path / "out", workers=1, progress=False)
    assert calls == ["probe"]  # units, manifest, table and the pool check all use the carried one
    for module in (store, table, runner):
        assert not hasattr(module, "get_experiment")
