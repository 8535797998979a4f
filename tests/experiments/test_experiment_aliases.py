"""Names the API reference showed before the drive became a package stay importable: from the
package itself, from the old ``drive_report`` module (which warns once), and ``load_runs`` from
the consultant's ``experiment`` module (warns once)."""

from __future__ import annotations

import subprocess
import sys

import pytest

OLD_DRIVE = [
    "DRIVE_VARIANTS", "SMOKE", "DriveConfig", "DriveParams", "eval_mean_seconds", "evaluate", "evaluation_seeds",
    "load_replay_npz", "make_env", "metric_curve", "run_drive", "run_seed", "save_replay_npz", "RunLocked",
    "BOX", "LAST_EPISODES", "LAST_EVALUATIONS", "TAIL", "ENV_ID", "EPISODE_FIELDS", "EVAL_FIELDS", "mean_curve",
    "register",
]  # fmt: skip
OLD_REPORT = ["markdown_table", "print_summary", "read_runs", "summarise", "write_report", "REPORT_FILES"]


def _run(code: str) -> subprocess.CompletedProcess:
    argv = [sys.executable, "-W", "always::DeprecationWarning", "-c", code]
    return subprocess.run(argv, capture_output=True, text=True)


def test_the_drive_package_offers_every_name_the_module_did():
    out = _run(f"import asrn.experiments.drive as d; print([n for n in {OLD_DRIVE!r} if not hasattr(d, n)])")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]" and "DeprecationWarning" not in out.stderr


def test_drive_report_is_an_alias_that_warns_once():
    code = (
        "import asrn.experiments.drive_report as r, asrn.experiments.drive.report as new\n"
        "import asrn.experiments.drive_report\n"
        f"print(all(getattr(r, n) is getattr(new, n) for n in {OLD_REPORT!r}))\n"
    )
    out = _run(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "True"
    assert out.stderr.count("DeprecationWarning") == 1 and "asrn.experiments.drive.report" in out.stderr


def test_load_runs_of_the_consultant_experiment_module_warns_once():
    code = (
        "from asrn.experiments.consultant.experiment import load_runs\n"
        "from asrn.experiments.consultant.experiment import load_runs as again\n"
        "from asrn.experiments.consultant.report import load_runs as new\n"
        "print(load_runs is new is again)\n"
    )
    out = _run(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "True" and out.stderr.count("DeprecationWarning") == 1


JAX_MOVED = {
    "asrn.jax.experiment": {
        "JaxConsultantConfig": "asrn.experiments.consultant_jax.config",
        "Condition": "asrn.experiments.consultant_jax.config",
        "check_variants": "asrn.experiments.consultant_jax.config",
        "JaxEngine": "asrn.experiments.consultant_jax.engine",
        "require_jax": "asrn.experiments.consultant_jax.engine",
        "Study": "asrn.experiments.consultant_jax.chunks",
        "run_chunks": "asrn.experiments.consultant_jax.chunks",
        "run_consultant_jax": "asrn.experiments.consultant_jax.experiment",
        "write_report": "asrn.experiments.consultant_jax.experiment",
        "JaxConsultantParams": "asrn.experiments.consultant_jax.sweep",
        "run_consultant_jax_unit": "asrn.experiments.consultant_jax.sweep",
    },
    "asrn.jax.dose": {
        "AMOUNTS": "asrn.experiments.dose_response.config",
        "run_dose_response": "asrn.experiments.dose_response.run",
        "summarise": "asrn.experiments.dose_response.report",
        "paired_difference": "asrn.experiments.dose_response.report",
        "cross_check": "asrn.experiments.dose_response.crosscheck",
        "newcombe_difference": "asrn.experiments.dose_response.crosscheck",
        "plot_dose": "asrn.experiments.dose_response.plot",
        "main": "asrn.experiments.dose_response.cli",
    },
    "asrn.jax.cli": {"main": "asrn.experiments.consultant_jax.cli", "cpu_flags": "asrn.experiments.consultant_jax.cli"},
}


def test_the_jax_experiments_old_names_are_aliases_that_warn_once():
    pytest.importorskip("jax")
    code = (
        "import importlib, warnings\n"
        f"moved = {JAX_MOVED!r}\n"
        "bad = []\n"
        "for old, names in moved.items():\n"
        "    mod = importlib.import_module(old)\n"
        "    for name, new in names.items():\n"
        "        with warnings.catch_warnings(record=True) as caught:\n"
        "            warnings.simplefilter('always')\n"
        "            first, again = getattr(mod, name), getattr(mod, name)\n"
        "        if not (first is again is getattr(importlib.import_module(new), name)):\n"
        "            bad.append(f'{old}.{name}')\n"
        "        msgs = [str(w.message) for w in caught if issubclass(w.category, DeprecationWarning)]\n"
        "        if len(msgs) != 1 or f'{new}.{name}' not in msgs[0]:\n"
        "            bad.append(f'{old}.{name} warned {msgs}')\n"
        "    if not set(names) <= set(dir(mod)):\n"
        "        bad.append(f'dir({old})')\n"
        "print(bad)\n"
    )
    out = _run(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
