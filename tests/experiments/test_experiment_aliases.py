"""Names the API reference showed before the drive became a package stay importable: from the
package itself, from the old ``drive_report`` module (which warns once), and ``load_runs`` from
the consultant's ``experiment`` module (warns once)."""

from __future__ import annotations

import subprocess
import sys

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
